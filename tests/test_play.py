"""The person-in-the-loop session, driven headless with scripted key presses: the human moves as the
keys say, the robot acts, a latent learner's latent and predicted action show, and the adaptation
key adapts PALM to the recorded person."""

import numpy as np
import pytest

pytest.importorskip("torchrl")

from experiments.play import ScriptedKeys, human_action_from_keys, play  # noqa: E402
from learners.api import get_learner, make_config  # noqa: E402
from populations.archive import Population  # noqa: E402


def test_keys_map_to_the_human_action():
    np.testing.assert_array_equal(human_action_from_keys({"d", "s"}, 2), [1.0, -1.0])
    np.testing.assert_array_equal(human_action_from_keys({"d", "a", "i"}, 4), [0.0, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="action dimensions"):
        human_action_from_keys(set(), 9)


def test_headless_session_with_scripted_keys(tmp_path, caplog):
    import logging

    caplog.set_level(logging.INFO, logger="experiments.play")
    population = Population.load("zoo:reacher")
    from experiments.play import with_adapters
    from learners.adapters import make_adapter

    config = make_config("palm", {"iterations": 1, "num_envs": 2, "epochs": 1, "minibatches": 1, "checkpoint_every": 1})
    learner = get_learner("palm")(config)
    policy = learner.train(population, str(tmp_path / "palm"))
    same, adapt = with_adapters(policy, learner, [make_adapter("algorithm2", {"steps": 2})], population)
    assert same is policy  # an adapter between episodes changes nothing until the t key
    presses = ["d"] * 30 + ["w"] * 30 + [set()] * 40 + ["t"] + ["a"] * 30 + ["q"]
    steps = play("AssistiveReacher-v1", policy, ScriptedKeys(presses), episodes=3, adapt=adapt,
                 condition=population.members("test")[0].condition, seed=0)
    first = [s for s in steps if s.episode == 0]
    assert len(first) == 100 and steps[-1].episode == 1 and len(steps) == 100 + 31  # t, 30 a, then q ends it
    x = np.array([s.human_observation[0] for s in first])
    y = np.array([s.human_observation[1] for s in first])
    assert x[29] - x[0] > 0.02 and abs(y[29] - y[0]) < x[29] - x[0]  # d pushes the human along +x
    assert y[59] - y[30] > 0.02  # w along +y
    np.testing.assert_array_equal(first[0].human_action, [1.0, 0.0])
    robot = np.array([s.robot_action for s in steps])
    assert np.isfinite(robot).all() and robot.std(axis=0).max() > 0  # the robot acts
    assert first[10].latent.shape == (4,) and first[10].predicted_human_action.shape == (2,)
    assert "adapted to the person on 100 steps" in caplog.text  # the t key: Algorithm 2 on the recorded person
    later = [s for s in steps if s.episode == 1]
    assert np.all([s.human_action[0] == -1.0 for s in later[1:30]])  # a: -x after the adaptation key


def test_a_robot_adapting_within_the_episode_shows_its_shift_and_keeps_it_across_episodes(tmp_path):
    from experiments.play import describe, with_adapters
    from learners.adapters import make_adapter
    from learners.palm.online import LatentOffsetPolicy

    population = Population.load("zoo:reacher")
    config = make_config("palm", {"iterations": 1, "num_envs": 2, "epochs": 1, "minibatches": 1, "checkpoint_every": 1})
    learner = get_learner("palm")(config)
    plan = [make_adapter("online-offset", {"lr": 0.5})]
    online, adapt = with_adapters(learner.train(population, str(tmp_path / "palm")), learner, plan, population)
    assert isinstance(online, LatentOffsetPolicy) and online.bias.shape == (100, 4)  # the train humans' offset, per step
    steps = play("AssistiveReacher-v1", online, ScriptedKeys(["a"] * 150), episodes=2, adapt=adapt,
                 condition=population.members("test")[0].condition, seed=0)
    assert len(steps) == 200 and all(s.latent_shift is not None and s.latent_shift.shape == (4,) for s in steps)
    assert steps[0].latent_shift.any() == False  # noqa: E712 (nothing seen of the person yet: no shift)
    assert np.linalg.norm(steps[99].latent_shift) > 0 and "shift " in describe(steps[99])
    assert online.history.counts().tolist() == [200]  # the second episode goes on from the first: the same person


@pytest.mark.parametrize("learner, shown", [("belief", "task belief"), ("bayes", "task posterior")])
def test_a_task_belief_shows_live_beside_the_true_task(tmp_path, learner, shown):
    from experiments.play import describe

    population = Population.load("zoo:reacher")
    config = make_config(learner, {"iterations": 1, "num_envs": 2, "epochs": 1, "minibatches": 1, "checkpoint_every": 1})
    policy = get_learner(learner)(config).train(population, str(tmp_path / learner))
    condition = population.members("test")[0].condition
    steps = play("AssistiveReacher-v1", policy, ScriptedKeys(["d"] * 5 + ["q"]), episodes=1, condition=condition, seed=0)
    assert len(steps) == 5 and steps[3].latent.shape == (2,) and steps[3].task.shape == (2,)  # the reacher's goal
    line = describe(steps[3])
    assert f"{shown} " in line and " task " in line.replace(shown, "")


@pytest.mark.parametrize("labels, name", [("people", "familiar"), ("return", "own GRU better"), ("both", "own GRU chosen")])
def test_the_gate_shows_live_how_familiar_the_person_looks(tmp_path, labels, name):
    from experiments.play import describe
    from learners.mixed_draws import PopulationUnion
    from partner_draws import RenamedDraw

    population = Population.load("zoo:reacher")
    union = PopulationUnion([population, RenamedDraw(population, "partner")])
    config = make_config("gate", {"iterations": 1, "num_envs": 2, "epochs": 1, "minibatches": 1, "checkpoint_every": 1,
                                  "gate_iterations": 2, "gate_own_scenes": 2, "gate_stranger_scenes": 2, "gate_batch": 8,
                                  "gate_labels": labels})
    policy = get_learner("gate")(config).train(union, str(tmp_path / "gate"))
    steps = play("AssistiveReacher-v1", policy, ScriptedKeys(["d"] * 5 + ["q"]), episodes=1,
                 condition=population.members("train")[0].condition, seed=0)
    assert len(steps) == 5 and steps[0].latent.tolist() == [0.5]  # no evidence at the first step
    assert all(0 < s.latent[0] < 1 for s in steps) and f"{name} " in describe(steps[3])
