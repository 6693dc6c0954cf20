"""Scene-keyed randomness and the scene budget: how many scenes play at once changes no number."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import assistive_marl
from assistive_marl.randomness import PURPOSES, derive_seed, generator, seed_sequence
from assistive_marl.vector import VectorEnv


def test_streams_depend_on_seed_purpose_and_key_only():
    assert derive_seed(3, "scene", 5, 0) == derive_seed(3, "scene", 5, 0)
    # a SeedSequence with that spawn key, worked out independently of the module's helpers
    import zlib

    expected = np.random.SeedSequence(3, spawn_key=(zlib.crc32(b"scene"), 5, 0)).generate_state(1)[0] >> 1
    assert derive_seed(3, "scene", 5, 0) == int(expected)
    seeds = {derive_seed(3, p, 1) for p in PURPOSES} | {derive_seed(4, "scene", 1), derive_seed(3, "scene", 2)}
    assert len(seeds) == len(PURPOSES) + 2  # purposes, seeds and keys all separate the streams
    assert all(0 <= s < 2**31 for s in seeds)
    assert generator(0, "policy-noise", 1).standard_normal() == generator(0, "policy-noise", 1).standard_normal()
    with pytest.raises(ValueError, match="purpose"):
        seed_sequence(0, "evalution")
    with pytest.raises(ValueError, match="seed"):
        seed_sequence(-1, "scene")
    with pytest.raises(ValueError, match="key"):
        seed_sequence(0, "scene", -2)


def test_row_blocks_place_each_row_at_its_key():
    from learners.rl.rows import ROW_BLOCK, by_blocks

    def position_dependent(x):  # a row's result depends on its place in the block, as a BLAS kernel's may
        return x + torch.arange(x.shape[0], dtype=x.dtype)[:, None], x.sum(-1)

    x = torch.randn(70, 3)
    keys = np.arange(70) + 5
    full_a, full_b = by_blocks(position_dependent, (x,), keys)
    expected = x + torch.as_tensor((keys % ROW_BLOCK).astype(np.float32))[:, None]
    torch.testing.assert_close(full_a, expected, rtol=0, atol=0)
    picked = np.array([0, 3, 40, 69])
    a, b = by_blocks(position_dependent, (x[picked],), keys[picked])
    assert torch.equal(a, full_a[picked]) and torch.equal(b, full_b[picked])
    out = by_blocks(lambda v: v * 2.0, (x.numpy()[picked],), keys[picked])  # numpy in, numpy out
    np.testing.assert_array_equal(out, x.numpy()[picked] * 2.0)


def test_vector_env_takes_a_seed_per_scene_and_lends_views():
    env_id = "AssistiveReacher-v1"
    vector = VectorEnv(env_id, 3)
    obs, _ = vector.reset(seed=[7, 2, 9])
    single = assistive_marl.make(env_id)
    alone, _ = single.reset(seed=2)
    np.testing.assert_array_equal(obs["robot_0"][1], alone["robot_0"])
    with pytest.raises(ValueError, match="list of 3 ints"):
        vector.reset(seed=[1, 2])
    view = vector.view(2)
    view_obs, _ = view.reset(seed=[2, 7])
    np.testing.assert_array_equal(view_obs["robot_0"][0], alone["robot_0"])
    view.close()
    assert len(vector.envs) == 3  # the view's close leaves the scenes open
    vector.step({a: np.zeros((3, vector.single_action_spaces[a].shape[0])) for a in vector.possible_agents})
    with pytest.raises(ValueError, match="num_envs"):
        vector.view(4)
    vector.close()
    single.close()


def _random_palm(population):
    from learners.api import get_learner, make_config
    from learners.frozen import FrozenHumanVectorEnv
    from learners.model import RobotDims
    from learners.policy import TrainedPolicy

    env = FrozenHumanVectorEnv(population, "train", 1)
    dims = RobotDims(env.robot_obs_dim, env.human_action_dim, env.robot_action_dim, env.vector.envs[0].task_dim, len(env.members))
    env.close()
    torch.manual_seed(0)
    learner = get_learner("palm")(make_config("palm", {}))
    return TrainedPolicy(learner.build_model(dims).eval())


@pytest.mark.slow  # an equivalence; CI runs it with the slow ones (the default suite's 6-minute budget)
def test_an_evaluation_gives_the_same_numbers_in_chunks_of_any_size(mini_archive):
    from learners.evaluation import member_evaluation
    from populations.archive import Population

    population = Population.load(mini_archive)
    members = population.members("train")
    episodes = -(-40 // len(members))  # at least 40 scenes: more than one chunk of 32
    policy = _random_palm(population)
    results = {size: member_evaluation(population, members, policy, episodes, seed=3, trace=True, budget=size) for size in (7, 32, 200)}
    whole = results[200]
    for size in (7, 32):
        np.testing.assert_array_equal(results[size].returns, whole.returns)
        np.testing.assert_array_equal(results[size].metric, whole.metric)
        np.testing.assert_array_equal(results[size].human_actions, whole.human_actions)
        np.testing.assert_array_equal(results[size].tasks, whole.tasks)
    assert len(np.unique(whole.returns)) > 1
    # another seed draws other scenes
    assert not np.array_equal(member_evaluation(population, members, policy, episodes, seed=4, budget=200).returns, whole.returns)


def test_evaluations_of_other_robots_never_ask_the_experts(mini_archive):
    from learners.evaluation import member_evaluation
    from populations.archive import Population

    population = Population.load(mini_archive)
    calls = []
    real = population.expert
    population.expert = lambda member: calls.append(member) or real(member)
    member_evaluation(population, population.members("test"), "zero", 1)
    assert calls == []
    member_evaluation(population, population.members("test"), "expert", 1)
    assert calls  # the expert reference asks them


@pytest.mark.parametrize("learner_name", ["palm", "rma-param"])
def test_training_in_chunks_gives_bit_identical_weights(mini_archive, tmp_path, monkeypatch, learner_name):
    from safetensors.torch import load_file

    from learners.api import get_learner, make_config
    from populations.archive import Population

    population = Population.load(mini_archive)
    overrides = {"iterations": 2, "num_envs": 9, "epochs": 1, "minibatches": 3, "checkpoint_every": 2}
    if learner_name.startswith("rma"):
        overrides.update(adapter_iterations=1, adapter_epochs=1)
    weights = {}
    for budget in (9, 3):  # the rollout in one chunk, then in three
        monkeypatch.setenv("ASSISTIVE_MARL_MAX_SCENES", str(budget))
        learner = get_learner(learner_name)(make_config(learner_name, overrides))
        run_dir = tmp_path / f"b{budget}"
        learner.train(population, str(run_dir))
        files = sorted((run_dir / "checkpoints").rglob("*.safetensors")) + sorted((run_dir / "adapter").rglob("*.safetensors"))
        assert files
        weights[budget] = {f.relative_to(run_dir).as_posix(): load_file(str(f)) for f in files}
    assert weights[9].keys() == weights[3].keys()
    for name, tensors in weights[9].items():
        for key, value in tensors.items():
            assert torch.equal(value, weights[3][name][key]), (name, key)


def test_the_scene_budget_is_checked(monkeypatch):
    from learners.rollout import scene_budget

    monkeypatch.setenv("ASSISTIVE_MARL_MAX_SCENES", "0")
    with pytest.raises(ValueError, match="ASSISTIVE_MARL_MAX_SCENES: expected a positive int"):
        scene_budget()
    monkeypatch.setenv("ASSISTIVE_MARL_MAX_SCENES", "12")
    assert scene_budget() == 12
    monkeypatch.delenv("ASSISTIVE_MARL_MAX_SCENES")
    assert scene_budget() == 32


def test_the_command_line_sets_the_scene_budget_for_its_workers(monkeypatch, capsys):
    import os

    from assistive_marl.cli import main

    monkeypatch.delenv("ASSISTIVE_MARL_MAX_SCENES", raising=False)
    with pytest.raises(SystemExit) as exit_info:
        main(["probe", "zoo:itch-d1", "--max-scenes", "0"])
    assert exit_info.value.code == 2 and "--max-scenes: expected a positive int, got '0'" in capsys.readouterr().err
    from populations.archive import Population

    seen = []

    def load(path):  # what the command (and the workers it would start) sees
        seen.append(os.environ.get("ASSISTIVE_MARL_MAX_SCENES"))
        raise ValueError(f"{path}: not an archive")

    monkeypatch.setattr(Population, "load", staticmethod(load))
    assert main(["probe", "no-such-archive", "--max-scenes", "7"]) == 2  # fails on the archive, after setting the budget
    assert seen == ["7"]
    assert "ASSISTIVE_MARL_MAX_SCENES" not in os.environ  # given back as it was: no leak into later tests
