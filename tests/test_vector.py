"""Batched stepping: the numpy VectorEnv and its TorchRL view."""

import os
import sys
import warnings

import numpy as np
import pytest

import assistive_marl
from assistive_marl.vector import VectorEnv


def test_batched_scenes_equal_single_envs_seeded_alike(env_id):
    B = 3
    vec = VectorEnv(env_id, B)
    obs, _ = vec.reset(seed=10)
    singles = [assistive_marl.make(env_id) for _ in range(B)]
    for i, single in enumerate(singles):
        first, _ = single.reset(seed=10 + i)
        np.testing.assert_array_equal(first["robot_0"], obs["robot_0"][i])
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(singles[0].max_steps + 20):  # across an auto-reset
        actions = {a: rng.uniform(-1, 1, (B, vec.single_action_spaces[a].shape[0])) for a in vec.possible_agents}
        obs, rewards, _, truncations, infos = vec.step(actions)
        for i, single in enumerate(singles):
            o, r, _, trunc, info = single.step({a: actions[a][i] for a in actions})
            assert r["robot_0"] == rewards[i]
            assert infos["task_reward"][i] == pytest.approx(info["robot_0"]["task_reward"])
            if trunc["robot_0"]:
                ended += 1
                np.testing.assert_array_equal(infos["final_observation"]["human_0"][i], o["human_0"])
                o, _ = single.reset()
            for agent in vec.possible_agents:
                np.testing.assert_array_equal(o[agent], obs[agent][i])
    assert ended == B
    vec.close()
    for single in singles:
        single.close()


def test_vector_bad_actions_and_masked_reset():
    def goal(angle):  # the human's task block: the goal at (0, 0.5) + 0.3 (cos, sin) of its angle
        return [0.3 * np.cos(angle), 0.5 + 0.3 * np.sin(angle)]

    vec = VectorEnv("AssistiveReacher-v0", 2)
    obs, _ = vec.reset(seed=0, options={"conditions": [{"goal_angle": 0.5}, None]})
    assert vec.conditions[0]["goal_angle"] == 0.5
    np.testing.assert_allclose(obs["human_0"][0, 8:10], goal(0.5), rtol=0, atol=1e-6)  # scene 0 plays the condition given
    np.testing.assert_allclose(obs["human_0"][1, 8:10], goal(vec.conditions[1]["goal_angle"]), rtol=0, atol=1e-6)  # scene 1 its draw
    with pytest.raises(ValueError, match=r"robot_0.*expected shape \(2, 2\)"):
        vec.step({"human_0": np.zeros((2, 2)), "robot_0": np.zeros((3, 2))})
    with pytest.raises(ValueError, match=r"human_0.*scenes \[1\]"):
        vec.step({"human_0": np.array([[0, 0], [np.nan, 0]]), "robot_0": np.zeros((2, 2))})
    before = vec.conditions[1]
    masked, _ = vec.reset(mask=[True, False], options={"condition": {"goal_angle": 1.0}})
    assert vec.conditions[0]["goal_angle"] == 1.0 and vec.conditions[1] == before
    np.testing.assert_allclose(masked["human_0"][0, 8:10], goal(1.0), rtol=0, atol=1e-6)
    np.testing.assert_array_equal(masked["human_0"][1], obs["human_0"][1])  # the steps were refused: the scene not reset is as it was
    with pytest.raises(ValueError, match="mask"):
        vec.reset(mask=[True])
    vec.close()


def _played_after(zoo: str, clears: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scene keys 0-7 with the shipped population's train humans and random robot actions: seed 1's
    episode in scenes built for it, the same in scenes that have just played seed 0, and v0's default
    scenes built for it (robot observations, [steps, scenes, dims])."""
    from learners.frozen import FrozenHumanVectorEnv
    from populations.archive import Population

    population = Population.load(f"zoo:{zoo}")

    def scenes(reset_clears_contacts: bool) -> FrozenHumanVectorEnv:
        vector = VectorEnv(population.env_id, 8, autoreset=False, robot_observes_task=True,
                           reset_clears_contacts=reset_clears_contacts)
        return FrozenHumanVectorEnv(population, "train", 8, seed=0, vector=vector)

    def episode(env: FrozenHumanVectorEnv, seed: int) -> np.ndarray:
        env.reset(seed=seed)
        rng = np.random.default_rng(seed)
        seen = [env._obs["robot_0"].copy()]
        for _ in range(env.max_steps):
            env.step(rng.uniform(-1, 1, (env.num_envs, env.robot_action_dim)))
            seen.append(env._obs["robot_0"].copy())
        return np.stack(seen)

    used = scenes(clears)
    episode(used, 0)
    return episode(scenes(clears), 1), episode(used, 1), episode(scenes(False), 1)


@pytest.mark.parametrize("zoo", ["itch-d2", "bathing"])
def test_a_contact_scene_resets_as_a_fresh_one_only_when_asked(zoo):
    """v0 (frozen): Bullet keeps a touching pair's contact manifold across a reset that moves the
    bodies, so an episode after one that ended in contact differs (measured: one scene of the eight,
    by 2e-3 to 7e-3, from its first step). ``reset_clears_contacts=True``: the same episode in used and
    in fresh scenes, and a first episode as v0's."""
    with pytest.raises(ValueError, match="reset_clears_contacts: expected True or False, got 1"):
        assistive_marl.make("BedBathing-v0", reset_clears_contacts=1)
    fresh, used, first_v0 = _played_after(zoo, clears=False)
    assert not np.array_equal(fresh, used)
    assert np.abs(fresh - used).max() < 0.1  # a warm start's difference, not another episode
    fresh, used, first_v0 = _played_after(zoo, clears=True)
    np.testing.assert_array_equal(used, fresh)
    np.testing.assert_array_equal(fresh, first_v0)


def test_torch_env_matches_pettingzoo_wrapper_specs(env_id):
    pytest.importorskip("torchrl")
    from torchrl.envs import PettingZooWrapper
    from torchrl.envs.utils import check_env_specs

    from learners.rl.torch_env import AssistiveTorchEnv

    B = 4
    env = AssistiveTorchEnv(env_id, B, seed=0)
    check_env_specs(env)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = PettingZooWrapper(assistive_marl.make(env_id), use_mask=False, seed=0)
    for name in ("full_observation_spec", "full_action_spec", "full_reward_spec", "full_done_spec"):
        ours, theirs = getattr(env, name), getattr(ref, name)
        assert ours == theirs.expand(B, *theirs.shape), name
    rollout = env.rollout(3)
    single = ref.rollout(3)
    assert set(rollout.keys(True, True)) == set(single.keys(True, True))
    for key in single.keys(True, True):
        assert rollout.get(key).shape[2:] == single.get(key).shape[1:], key
    env.close()
    ref.close()


def test_torch_env_resets_only_done_scenes():
    pytest.importorskip("torchrl")
    import torch

    from learners.rl.torch_env import AssistiveTorchEnv

    env = AssistiveTorchEnv("AssistiveReacher-v0", 2, seed=0, condition_sampler=lambda rng: {"goal_angle": float(rng.uniform(0, 1))})
    td = env.reset()
    angles = [c["goal_angle"] for c in env.vector.conditions]
    assert all(0 <= a <= 1 for a in angles)
    td.set("_reset", torch.tensor([[True], [False]]))
    env.reset(td)
    after = [c["goal_angle"] for c in env.vector.conditions]
    assert after[1] == angles[1] and after[0] != angles[0]
    env.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; malloc_trim is glibc's")
def test_closing_a_vector_env_returns_its_memory(monkeypatch):
    # each scene is a PyBullet client of ~30 MB of heap; glibc kept it mapped after close (the second
    # round below stayed at its peak), so a process that once evaluated 200 scenes held ~7 GB
    def rss_mb():
        with open("/proc/self/statm") as handle:
            return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6

    monkeypatch.setattr(VectorEnv, "release_memory_at", 20)  # the default (64 scenes) takes 2.4 GB to test
    VectorEnv("ItchScratching-v0", 20, scenes_per_client=1).close()  # a first round leaves the heap fragmented
    base = rss_mb()
    vec = VectorEnv("ItchScratching-v0", 20, scenes_per_client=1)  # a client each (packed scenes: tests/test_packing.py)
    vec.reset(seed=0)
    peak = rss_mb()
    vec.close()
    assert peak - base > 20 * 15, "expected the scenes to take memory"
    assert rss_mb() - base < 0.3 * (peak - base)
