"""PettingZoo's own API and seed tests, TorchRL's wrapper and spec check, over every env."""

import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import assistive_marl
from assistive_marl.envs.assistive_reacher_v1 import AssistiveReacherV1Env
from assistive_marl.registration import spec
from conftest import random_actions


def test_parallel_api(env_id):
    env = assistive_marl.make(env_id)
    parallel_api_test(env, num_cycles=250)
    env.close()


def test_aec_api(env_id):
    module = __import__(spec(env_id).load().__module__, fromlist=["env"])
    aec = module.env()
    api_test(aec, num_cycles=250)
    aec.close()


def test_seed(env_id):
    parallel_seed_test(lambda: assistive_marl.make(env_id), num_cycles=50)


def test_trajectories_reproducible(env_id):
    """Two instances seeded alike give identical full episodes (obs, rewards, infos)."""
    runs = []
    for _ in range(2):
        env = assistive_marl.make(env_id)
        obs, _ = env.reset(seed=7)
        rng = np.random.default_rng(3)
        trace = [obs["robot_0"].copy()]
        while env.agents:
            obs, rew, _, _, info = env.step(random_actions(env, rng))
            trace += [obs["human_0"], obs["robot_0"], np.array([rew["robot_0"], info["robot_0"]["task_reward"]])]
        runs.append(np.concatenate(trace))
        env.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def _episode(env, seed):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = [obs["robot_0"]]
    while env.agents:
        obs, rew, _, _, _ = env.step(random_actions(env, rng))
        trace += [obs["human_0"], np.array([rew["robot_0"]])]
    return np.concatenate(trace)


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copy_is_a_new_env_with_a_world_of_its_own(env_id, how):
    """SuperSuit's vector copies and multiprocessing pickle envs: a copy is rebuilt from the
    constructor's arguments in its own PyBullet world (with the attributes copied, every copy drove
    the original's world and a deleted copy disconnected it)."""
    import copy
    import pickle

    env = assistive_marl.make(env_id, max_steps=20)
    env.reset(seed=5)
    twin = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert twin.unwrapped.max_steps == 20 and twin.unwrapped._client != env.unwrapped._client
    expected = _episode(assistive_marl.make(env_id, max_steps=20), 9)
    np.testing.assert_array_equal(_episode(twin, 9), expected)  # stepping the copy ...
    np.testing.assert_array_equal(_episode(env, 9), expected)  # ... left the original's world alone
    del twin
    np.testing.assert_array_equal(_episode(env, 9), expected)  # and deleting it did not close that world
    env.close()


def test_different_seeds_differ(env_id):
    firsts = []
    for seed in (0, 1):
        env = assistive_marl.make(env_id)
        obs, info = env.reset(seed=seed)
        firsts.append(np.concatenate((obs["human_0"], info["human_0"]["task"])))
        env.close()
    assert not np.array_equal(firsts[0], firsts[1])


def test_module_functions_and_metadata(env_id):
    module = __import__(spec(env_id).load().__module__, fromlist=["parallel_env"])
    par = module.parallel_env()
    assert par.metadata["name"].endswith("_v" + env_id.rsplit("-v", 1)[1])  # the id's version
    assert set(par.metadata["render_modes"]) == {"human", "rgb_array"}
    assert par.metadata["render_fps"] == 10  # one frame per env step of 0.1 s
    assert par.possible_agents == ["human_0", "robot_0"]
    par.close()


def test_episode_truncates_at_horizon(env):
    env.reset(seed=0)
    steps = 0
    while env.agents:
        _, _, terminations, truncations, _ = env.step({a: env.action_space(a).sample() for a in env.agents})
        steps += 1
        assert not any(terminations.values())
    assert steps == env.max_steps
    assert all(truncations.values())
    with pytest.raises(RuntimeError, match="reset"):
        env.step({a: env.action_space(a).sample() for a in env.possible_agents})


def test_reward_terms_sum_and_infos_stable(env):
    _, infos = env.reset(seed=0)
    keys = {a: set(i) for a, i in infos.items()}
    rng = np.random.default_rng(0)
    for _ in range(30):
        _, rewards, _, _, infos = env.step(random_actions(env, rng))
        for agent, info in infos.items():
            assert set(info) == keys[agent]
            terms = [v for k, v in info.items() if k.startswith("reward_")]
            assert len(terms) >= 4
            assert rewards[agent] == pytest.approx(sum(terms), abs=1e-9)
            task_terms = [v for k, v in info.items() if k.startswith("reward_") and "action" not in k]
            assert info["task_reward"] == pytest.approx(sum(task_terms), abs=1e-9)
            assert info["task"].shape == (env.task_dim,)
        assert rewards["human_0"] == rewards["robot_0"]


def test_observations_in_spaces(env):
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(20):
        for agent, o in obs.items():
            assert o.dtype == np.float32
            assert env.observation_space(agent).contains(o)
        obs, *_ = env.step(random_actions(env, rng))


def test_declared_metrics_are_reported(env):
    """``task_metric`` and ``episode_metrics`` name infos the env reports, with known reductions; what
    a rollout summary reports is read from them, never chosen by env id."""
    from assistive_marl.core import EPISODE_REDUCTIONS, reduce_episode

    _, infos = env.reset(seed=0)
    declared = dict(env.episode_metrics)
    assert declared, f"{env.env_id} declares no episode metrics"
    name, key, how = env.task_metric
    declared[name] = (key, how)
    for metric, (key, how) in declared.items():
        assert key in infos[env.possible_agents[0]], f"{metric}: info {key!r} not reported"
        assert how in EPISODE_REDUCTIONS
    per_step = np.array([[0.0, 2.0], [1.0, 0.0], [3.0, 0.0]])  # [T = 3, 2 scenes]
    np.testing.assert_array_equal(reduce_episode(per_step, "final"), [3.0, 0.0])
    np.testing.assert_array_equal(reduce_episode(per_step, "any"), [1.0, 1.0])
    np.testing.assert_array_equal(reduce_episode(per_step, "sum"), [4.0, 2.0])
    with pytest.raises(ValueError, match="episode reduction: expected one of"):
        reduce_episode(per_step, "mean")


def test_robot_observes_task_block(env_id):
    plain = assistive_marl.make(env_id)
    oracle = assistive_marl.make(env_id, robot_observes_task=True)
    o_plain, _ = plain.reset(seed=0)
    o_oracle, _ = oracle.reset(seed=0)
    n = plain.observation_space("robot_0").shape[0]
    assert oracle.observation_space("robot_0").shape[0] == n + plain.task_obs_dim
    np.testing.assert_array_equal(o_oracle["robot_0"][:n], o_plain["robot_0"])
    np.testing.assert_array_equal(o_oracle["robot_0"][n:], o_plain["human_0"][-plain.task_obs_dim:])
    plain.close()
    oracle.close()


def test_torchrl_wrapper_check_env_specs(env_id):
    pytest.importorskip("torchrl")
    import torch
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        wrapped = PettingZooWrapper(assistive_marl.make(env_id), use_mask=False, seed=0)
    check_env_specs(wrapped)
    td = wrapped.rollout(5)
    assert td["next", "human", "reward"].shape == (5, 1, 1)
    # the reward is shared, and it is the task reward plus both action costs (the env pages' table)
    assert torch.equal(td["next", "human", "reward"], td["next", "robot", "reward"])
    info = td["next", "robot", "info"]
    terms = info["task_reward"] + info["reward_human_action"] + info["reward_robot_action"]
    torch.testing.assert_close(td["next", "robot", "reward"], terms.reshape(5, 1, 1))
    assert td["robot", "action"].shape[-1] == assistive_marl.make(env_id).robot_action_dim
    assert ("next", "robot", "info", "task_reward") in td.keys(True, True)
    wrapped.close()


def test_rgb_render(env_id):
    env = assistive_marl.make(env_id, render_mode="rgb_array", render_width=64, render_height=48)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0  # something is drawn
    env.close()


def test_task_scalar_by_hand():
    reacher = assistive_marl.spec("AssistiveReacher-v1").load()
    np.testing.assert_allclose(reacher.task_scalar(np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])), [0, 90, 180, 270])
    itch = assistive_marl.spec("ItchScratching-v0").load()
    np.testing.assert_allclose(itch.task_scalar(np.array([[1.0, 0.25, 1.0, 0.0], [0.0, 0.75, 0.0, 1.0]])), [1.25, 0.75])



class _PluginReacher(AssistiveReacherV1Env):
    """A plug-in env that defines no constructor of its own."""


def test_a_subclass_without_its_own_constructor_copies_too():
    import copy
    import pickle

    from assistive_marl.core import AssistiveEnv

    assert hasattr(AssistiveEnv.__init__, "__wrapped__")  # the base records too, for direct subclasses
    env = _PluginReacher(max_steps=7)
    for twin in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        assert type(twin) is _PluginReacher and twin.max_steps == 7 and twin._client != env._client
        twin.close()
    env.close()
