"""The learner interface, its registry with third-party entry points, and the frozen-human views."""

import numpy as np
import pytest

pytest.importorskip("torchrl")

import assistive_marl  # noqa: E402
from assistive_marl.randomness import generator  # noqa: E402
from learners.api import Learner, LearnerConfig, get_learner, list_learners, load_policy, make_config, register_learner  # noqa: E402
from learners.frozen import FrozenHumanVectorEnv, RobotGymEnv  # noqa: E402
from populations.archive import Population  # noqa: E402


def test_third_party_learner_found_by_entry_point(third_party, mini_archive, tmp_path):
    assert "acme" in list_learners()
    cls = get_learner("acme")
    config = make_config("acme", {"hidden": 8, "seed": 3, "iterations": 1, "num_envs": 2, "epochs": 1, "minibatches": 2})
    assert config.hidden == 8 and config.seed == 3
    policy = cls(config).train(Population.load(mini_archive), run_dir=str(tmp_path / "acme"))
    loaded = load_policy(str(tmp_path / "acme"))  # found again through the entry point, from learner.json
    assert type(loaded.model).__name__ == "AcmeModel" and loaded.model.net_config.hidden == 8
    rng = np.random.default_rng(0)
    for robot in (policy, loaded):
        robot.reset(2)
    for _ in range(3):  # the window of 2 steps fills and slides alike in both
        obs = rng.uniform(-1, 1, (2, 25)).astype(np.float32)
        action = policy.act(obs)
        assert action.shape == (2, 7)
        np.testing.assert_array_equal(loaded.act(obs), action)  # the weights written are the weights trained
        for robot in (policy, loaded):
            robot.observe(np.zeros((2, 4), np.float32), action)


def test_registry_errors(third_party):
    with pytest.raises(ValueError, match=r"unknown learner 'palm-9'.*acme"):
        get_learner("palm-9")
    with pytest.raises(ValueError, match=r"unknown config key 'hiden'.*hidden"):
        make_config("acme", {"hiden": 1})
    with pytest.raises(ValueError, match=r"'hidden' expected int"):
        make_config("acme", {"hidden": "wide"})
    from learners.adapters import make_adapter

    with pytest.raises(ValueError, match=r"'lr_candidates' expected tuple \(a list: e\.g\. --set 'lr_candidates=\[0\.0001, "):
        make_adapter("algorithm2", {"lr_candidates": "0.0001,0.001"})  # what a user types on the command line
    assert make_adapter("algorithm2", {"lr_candidates": [1e-4, 1e-3]}).config.lr_candidates == (1e-4, 1e-3)
    with pytest.raises(ValueError, match="expected a AcmeConfig"):
        get_learner("acme")(LearnerConfig())

    class Nameless(Learner):
        def train(self, population, run_dir):
            raise NotImplementedError

    with pytest.raises(ValueError, match="non-empty name"):
        register_learner(Nameless)


def test_frozen_human_vector_env(mini_archive):
    population = Population.load(mini_archive)
    env = FrozenHumanVectorEnv(population, "train", num_envs=3, seed=0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (3, env.robot_obs_dim) == (3, 25)  # the robot's view: no task block
    # as documented: scene j draws its member, then its reset seed, from generator(seed, "scene", j, episode 0)
    members = population.members("train")
    for j in range(3):
        draws = generator(0, "scene", j, 0)
        member, scene_seed = int(draws.integers(len(members))), int(draws.integers(2**31))
        assert info["member"][j] == member
        lone = assistive_marl.make(population.env_id, robot_observes_task=True, **population.spec.env_kwargs)
        lone_obs, _ = lone.reset(seed=scene_seed, options={"condition": members[member].condition})
        lone.close()
        np.testing.assert_array_equal(obs[j], lone_obs["robot_0"][:25])
        # the DAgger label: the member's expert on the task-observing observation
        np.testing.assert_allclose(info["expert_action"][j], population.expert(members[member])(lone_obs["robot_0"][None])[0],
                                   rtol=0, atol=1e-6)
    steps = 0
    while True:
        obs, rewards, _, truncations, info = env.step(np.zeros((3, 7)))
        steps += 1
        assert np.all(np.abs(info["human_action"]) <= 1)
        if truncations.all():
            break
    assert steps == env.max_steps == 100  # the itch scratching horizon
    # the human in each scene is its member's frozen policy
    human = population.human(env.members[env._assigned[0]])
    obs_h = env._obs["human_0"]
    np.testing.assert_allclose(env._human_actions(obs_h)[0], human(obs_h[:1])[0], atol=1e-6)
    with pytest.raises(ValueError, match=r"robot action: expected shape \(3, 7\)"):
        env.step(np.zeros((3, 6)))
    env.close()


def test_robot_gym_env_passes_gymnasium_check(mini_archive):
    from gymnasium.utils.env_checker import check_env

    env = RobotGymEnv(Population.load(mini_archive), "train")
    check_env(env, skip_render_check=True)
    obs, info = env.reset(seed=1)
    again, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs, again)
    # +-3 is clipped to +-1: |a_R|^2 = 3 * 0.25 + 4 * 1 = 4.75, the cost -C_R * 0.05 * |a_R| with C_R = 1
    _, reward, terminated, truncated, info = env.step(np.array([0.5, -0.5, 0.5, 3.0, -3.0, 1.0, -1.0]))
    assert isinstance(reward, float) and not terminated and not truncated
    assert info["reward_robot_action"] == pytest.approx(-0.05 * np.sqrt(4.75), rel=1e-9)
    assert reward == pytest.approx(info["task_reward"] + info["reward_human_action"] + info["reward_robot_action"], abs=1e-9)
    assert info["expert_action"].shape == (7,)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.full(7, np.nan))
    env.close()


def test_frozen_human_torchrl_env(mini_archive):
    from torchrl.collectors import Collector
    from torchrl.envs.utils import check_env_specs

    from learners.frozen_torch import FrozenHumanTorchEnv
    from learners.rl.networks import MLPConfig, SamplingPolicy, make_actor

    env = FrozenHumanTorchEnv(Population.load(mini_archive), "train", num_envs=3, seed=0)
    check_env_specs(env)
    assert set(env.action_spec.keys()) == {"robot"}  # the human acts inside the env
    assert env.observation_spec["robot", "observation"].shape == (3, 1, 25)
    policy = SamplingPolicy({"robot": make_actor("robot", MLPConfig(25, 14, (16,)))})
    collector = Collector(env, policy, frames_per_batch=3 * 100, total_frames=3 * 100, auto_register_policy_transforms=False)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch["next", "robot", "info", "expert_action"].shape == (3, 100, 1, 7)
    assert batch["next", "robot", "info", "human_action"].abs().sum() > 0
    assert batch["next", "done"][:, -1].all()
    env.close()
