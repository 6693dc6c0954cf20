"""The known-people reader (learners.known_people): the reacher's person rebuilt from the robot's view, the
posterior worked out by hand, a planted goal read from a shipped network's actions (a held-out goal too) and a
stranger told apart by the fit, the gate's choice, the saved networks and their refusals, and (slow) a run whose
members are copied from an ``rma-gate`` run."""

import json
import math

import numpy as np
import pytest

pytest.importorskip("torchrl")

import torch  # noqa: E402

import assistive_marl  # noqa: E402
from learners.known_people import (KnownPeople, KnownPeopleGate, KnownPeoplePosterior, env_class_of)  # noqa: E402
from learners.rl.mlp import MLPConfig, build_mlp, deterministic_action  # noqa: E402
from test_gate import TINY, _Constant  # noqa: E402

REACHER = assistive_marl.spec("AssistiveReacher-v1").load()


def _shipped_reacher():
    from populations.archive import Population
    from populations.zoo import zoo_path

    return Population.load(zoo_path("reacher-far"))


def test_the_reacher_rebuilds_its_person_from_the_robots_view_and_lists_goals_around_the_circle():
    tasks, blocks = REACHER.task_hypotheses(4)
    np.testing.assert_allclose(tasks, [[1, 0], [0, 1], [-1, 0], [0, -1]], atol=1e-7)
    np.testing.assert_allclose(blocks, [[0.3, 0.5], [0.0, 0.8], [-0.3, 0.5], [0.0, 0.2]], atol=1e-7)
    env = assistive_marl.make("AssistiveReacher-v1")
    try:
        observations, _ = env.reset(seed=3, options={"condition": {"goal_angle": math.pi / 2}})
        np.testing.assert_allclose(observations["human_0"][8:10], blocks[1], atol=1e-6)  # the env's goal is the listed one
        previous, push = None, {"human_0": np.array([0.6, -0.3], np.float32), "robot_0": np.array([0.2, -0.1], np.float32)}
        for _ in range(12):
            robot = observations["robot_0"]
            rebuilt = REACHER.human_core_from_robot(robot[None], previous)[0]
            human = observations["human_0"][:8]
            np.testing.assert_allclose(rebuilt[[0, 1, 4, 5, 6, 7]], human[[0, 1, 4, 5, 6, 7]], atol=1e-6)
            # the velocity by finite differences: the step's mean over its two substeps, 3/4 of its end's from rest
            np.testing.assert_allclose(rebuilt[2:4], human[2:4], rtol=0.26, atol=1e-4)
            previous = robot[None]
            observations, *_ = env.step(push)
    finally:
        env.close()
    with pytest.raises(ValueError, match="positive int"):
        REACHER.task_hypotheses(0)


def test_an_env_whose_robot_cannot_rebuild_the_person_is_refused():
    with pytest.raises(ValueError, match="known-people-gate.*human_core_from_robot.*robot observes all the person observes"):
        env_class_of("ItchScratching-v0")
    with pytest.raises(ValueError, match="known-people-gate.*task_hypotheses.*robot observes all the person observes"):
        env_class_of("BedBathing-v0")


def _toward_goal(gain: float) -> tuple[torch.nn.Sequential, MLPConfig]:
    """A known person by hand: the action's mean is gain * (goal - position), a linear network of the 10 inputs."""
    config = MLPConfig(10, 4, ())
    network = build_mlp(config)
    with torch.no_grad():
        network[0].weight.zero_()
        network[0].bias.zero_()
        for i in range(2):
            network[0].weight[i, i], network[0].weight[i, 8 + i] = -gain, gain
    return network, config


def _people(*gains_and_penalties) -> KnownPeople:
    networks, configs = zip(*(_toward_goal(g) for g, _ in gains_and_penalties))
    return KnownPeople("AssistiveReacher-v1", list(networks), list(configs),
                       np.array([p for _, p in gains_and_penalties]), [f"run{i}" for i in range(len(networks))])


def test_the_posterior_by_hand():
    posterior = KnownPeoplePosterior(_people((1.0, 0.5), (2.0, 3.0)), REACHER, 4, sigma=0.5)
    posterior.reset(1)
    np.testing.assert_allclose(posterior.factors(), [[0.0, 0.0, 1.75]], atol=1e-12)  # uniform: the mean of everything
    assert posterior.best_error().tolist() == [0.0]
    # errors 0 for (network 1, goal 0), 2 sigma^2 ln 3 for (network 0, goal 1), large elsewhere
    posterior.errors[:] = 100.0
    posterior.errors[0, 1, 0], posterior.errors[0, 0, 1] = 0.0, 2 * 0.25 * math.log(3.0)
    posterior.steps[:] = 2
    # weights 3/4 on goal 0 (1, 0) with C_H 3, 1/4 on goal 1 (0, 1) with C_H 0.5
    np.testing.assert_allclose(posterior.factors(), [[0.75, 0.25, 0.75 * 3.0 + 0.25 * 0.5]], atol=1e-9)
    assert posterior.best_error() == pytest.approx([0.0])
    posterior.errors[0, 1, 0] = 0.16  # best error: sqrt(0.16 / (2 steps * 2 entries)) = 0.2
    assert posterior.best_error() == pytest.approx([0.2])
    fresh = KnownPeoplePosterior(_people((1.0, 0.5)), REACHER, 4, 0.5)
    with pytest.raises(ValueError, match="observe_state first"):
        fresh.update(np.zeros((1, 2)))
    fresh.reset(1)
    fresh.observe_state(np.zeros((1, 8)))
    with pytest.raises(ValueError, match=r"shape \(1, 2\), got shape \(1, 3\)"):
        fresh.update(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        fresh.update(np.array([[np.nan, 0.0]]))


def _play(posterior: KnownPeoplePosterior, person, goal: np.ndarray, steps: int = 6) -> None:
    """The person acting on their own observation at ``goal`` as they move (a robot that holds still)."""
    position, velocity, previous = np.array([0.0, 0.5]), np.zeros(2), None
    posterior.reset(1)
    for t in range(steps):
        robot = np.concatenate(([0.4, 2.3], position, [0.0, 0.35, 0.0, t / 100]))[None]
        posterior.observe_state(robot)
        human = np.concatenate((position, velocity, [0.0, 0.35, 0.0, t / 100], goal)).astype(np.float32)
        action = person(human[None])
        posterior.update(action)
        velocity = 0.5 * velocity + 0.1 * action[0]
        position = position + 0.1 * velocity


def test_a_planted_goal_is_read_from_a_shipped_networks_actions_and_a_stranger_fits_no_hypothesis():
    population = _shipped_reacher()
    people = KnownPeople.from_population(population)
    assert sorted(people.penalties.tolist()) == sorted({m.condition["human_action_penalty"] for m in population.members("train")})
    posterior = KnownPeoplePosterior(people, REACHER, 72, sigma=0.1)
    test_goal = next(m for m in population.members("test") if m.condition["human_action_penalty"] == people.penalties[0])
    angle = round(test_goal.condition["goal_angle"] / (2 * math.pi / 72)) * (2 * math.pi / 72)  # a held-out goal on the grid
    goal = np.array([0.3 * math.cos(angle), 0.5 + 0.3 * math.sin(angle)], dtype=np.float32)
    person = population.human(test_goal)
    _play(posterior, person, goal)
    task = posterior.factors()[0, :2]
    assert np.degrees(abs(math.atan2(task[1], task[0]) - math.atan2(math.sin(angle), math.cos(angle)))) < 3.0
    assert posterior.weights()[0, 0].sum() > 0.9  # the person's own network carries the posterior (C_H 0.5 and 3 act alike here)
    assert posterior.best_error()[0] < 0.005  # the velocity's reconstruction is the only error
    # a stranger: the same person pushing half as hard fits no (network, goal) as well (a push turned by some angle
    # would: it is nearly the push at another goal)
    _play(posterior, lambda obs: 0.5 * person(obs), goal)
    assert posterior.best_error()[0] > 0.02


class _Reading(_Constant):
    """A stand-in own member whose posterior is a given one."""

    def __init__(self, value, posterior):
        super().__init__(value)
        self.posterior = posterior


def test_the_gate_lets_the_own_member_act_while_a_known_person_fits():
    posterior = KnownPeoplePosterior(_people((1.0, 0.5)), REACHER, 8, sigma=0.1)
    own, strangers = _Reading(1.0, posterior), _Constant(-1.0)
    gate = KnownPeopleGate(own, strangers, familiar_error=0.02)
    gate.reset(2)
    assert gate.latent() is None
    chosen = []
    known, _ = _toward_goal(1.0)
    for t in range(4):
        robot = np.tile(np.concatenate(([0.4, 2.3], [0.0, 0.5 + 0.01 * t], [0.0, 0.35, 0.0, t / 100])), (2, 1))
        action = gate.act(robot)
        chosen.append(action[:, 0].tolist())
        human = np.concatenate((posterior._state, np.tile([0.3, 0.5], (2, 1))), axis=-1).astype(np.float32)
        person = deterministic_action(known, torch.as_tensor(human)).numpy()
        person[1] *= 0.3  # scene 1: a stranger, pushing at 0.3 of the strength the known person would at any goal
        gate.observe(person, action)
    # the first step before any action: the own member in both; then scene 1's fit is off
    assert chosen == [[1.0, 1.0]] + [[1.0, -1.0]] * 3, chosen
    latent = gate.latent()
    assert latent.shape == (2, 3) and latent[0, 2] < 0.02 < latent[1, 2]
    assert len(own.observed) == len(strangers.observed) == 4  # both members saw every step


def test_saved_people_load_as_the_same_networks_and_a_broken_folder_is_refused(tmp_path):
    people = _people((1.0, 0.5), (2.0, 3.0))
    assert KnownPeople.load(str(tmp_path / "none")) is None
    people.save(str(tmp_path / "kp"))
    loaded = KnownPeople.load(str(tmp_path / "kp"))
    x = torch.randn(5, 10)
    for a, b in zip(people.networks, loaded.networks):
        assert torch.equal(a(x), b(x))
    assert loaded.env_id == people.env_id and loaded.penalties.tolist() == [0.5, 3.0] and loaded.runs == ["run0", "run1"]
    (tmp_path / "kp" / "human-1.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="unreadable known people"):
        KnownPeople.load(str(tmp_path / "kp"))
    record = json.loads((tmp_path / "kp" / "people.json").read_text())
    del record["env_id"]
    (tmp_path / "kp" / "people.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match="unreadable known people"):
        KnownPeople.load(str(tmp_path / "kp"))


@pytest.mark.slow  # CI runs it with the slow ones (the default suite's 6-minute budget)
def test_a_run_copies_an_rma_gate_runs_members_saves_its_people_and_loads_as_trained(tmp_path):
    from learners.api import get_learner, load_policy, make_config
    from learners.evaluation import member_evaluation
    from learners.mixed_draws import PopulationUnion
    from test_conv_gate import _draws

    union = PopulationUnion(_draws(_shipped_reacher(), 3))
    members = {**{k: v for k, v in TINY.items()}, "adapter_iterations": 2}
    get_learner("rma-gate")(make_config("rma-gate", {**members, "gate_own_scenes": 4, "gate_stranger_scenes": 4,
                                                     "gate_iterations": 2, "gate_batch": 16})).train(union, str(tmp_path / "gate"))
    knobs = {**members, "strangers_member": "rma", "member_run": "../gate"}
    run = tmp_path / "known"
    policy = get_learner("known-people-gate")(make_config("known-people-gate", knobs)).train(union, str(run))
    for part in ("own", "strangers"):  # copied, not trained again: the same checkpoints and logs
        for name in ("log.csv", "checkpoints/latest.json"):
            assert (run / part / name).read_bytes() == (tmp_path / "gate" / part / name).read_bytes()
    assert not (run / "gate").exists() and (run / "known-people" / "people.json").exists()
    assert len(policy.posterior.people.networks) == len({m.run for m in union.populations[0].members("train")})
    people = union.populations[0].members("train")[:2]
    trained = member_evaluation(union.populations[0], people, policy, 1, seed=4).returns
    loaded = member_evaluation(union.populations[0], people, load_policy(str(run)), 1, seed=4).returns
    np.testing.assert_array_equal(trained, loaded)
    with pytest.raises(ValueError, match="other knobs.*adapter_iterations"):
        get_learner("known-people-gate")(make_config("known-people-gate", {**knobs, "adapter_iterations": 3})).train(
            union, str(tmp_path / "other"))


def test_a_preset_leaves_out_the_rows_whose_learner_refuses_a_populations_env():
    from experiments.pipeline import refused_rows
    from experiments.presets import PRESETS

    names = ("mlp", "known-people-gate-c16", "rma-gate-both-a100-transfer")
    refused = refused_rows(PRESETS["protocol"], names, "ItchScratching-v0")
    assert list(refused) == ["known-people-gate-c16"] and "human_core_from_robot" in refused["known-people-gate-c16"]
    assert refused_rows(PRESETS["protocol"], names, "AssistiveReacher-v1") == {}
