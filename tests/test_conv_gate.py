"""The ``conv-gate`` learner (learners.conv_gate): labels by the best member (per scene, per person), worked
out by hand; the choice by the mean logits so far, or once at a commit step; that its members are ``rma-param`` runs, one per draw, that copied
members give the same gate, and that it is refused without partner draws."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("torchrl")

import torch  # noqa: E402

from learners.conv_gate import (COMMIT_ROLLOUTS, ConventionGatedPolicy, best_member_labels, draw_of, person_labels,  # noqa: E402
                                without_own_draws)
from learners.mixed_draws import PopulationUnion  # noqa: E402
from partner_draws import RenamedDraw, log_rows, other_people  # noqa: E402
from test_gate import TINY, _Constant  # noqa: E402


def test_labels_are_the_best_member_weighted_by_what_a_blind_pick_loses():
    returns = np.array([[1.0, 5.0, 2.0], [3.0, 5.0, 2.0], [2.0, 2.0, 2.0]])  # [members, scenes]
    labels, weights = best_member_labels(returns)
    assert labels.tolist() == [1, 0, 0]  # scene 1: members 0 and 1 tie, the first wins; scene 2: all tie
    np.testing.assert_allclose(weights, [3.0 - 2.0, 5.0 - 4.0, 0.0])


def test_person_labels_are_the_best_member_of_the_persons_mean_return_on_each_of_their_scenes():
    returns = np.array([[1.0, 3.0, 4.0, 4.0], [2.0, 4.0, 1.0, 1.0]])  # [members, scenes]; scenes 0-1 person 7, 2-3 person 2
    labels, weights = person_labels(returns, np.array([7, 7, 2, 2]))
    # person 7: means (2, 3): member 1, a blind pick loses 3 - 2.5; person 2: (4, 1): member 0, 4 - 2.5
    assert labels.tolist() == [1, 1, 0, 0]
    np.testing.assert_allclose(weights, [0.5, 0.5, 1.5, 1.5])


def test_a_partner_draws_person_is_labelled_by_the_best_member_but_their_own_draws():
    returns = np.array([[1.0, 2.0, 0.0], [4.0, 5.0, 3.0], [3.0, 1.0, 9.0]])  # [members, scenes]; member k is draw k's
    left_out = without_own_draws(returns, np.array([0, 1, 2]))  # scene 0: an own person; 1: draw 1's; 2: draw 2's
    assert np.isnan(left_out[1, 1]) and np.isnan(left_out[2, 2]) and np.isnan(left_out).sum() == 2
    labels, weights = best_member_labels(left_out)
    # scene 0 as played: member 1, 4 - 8/3; scene 1 without member 1: member 0 (2 over 1), 2 - 1.5; scene 2 without 2: member 1
    assert labels.tolist() == [1, 0, 1]
    np.testing.assert_allclose(weights, [4.0 - 8.0 / 3.0, 0.5, 1.5])
    # scenes 1-2 one person of draw 2 (member 2 left out): means (1, 4): member 1, 4 - 2.5; scene 0 as above
    labels, weights = person_labels(without_own_draws(returns, np.array([0, 2, 2])), np.array([5, 6, 6]))
    assert labels.tolist() == [1, 1, 1]
    np.testing.assert_allclose(weights, [4.0 - 8.0 / 3.0, 1.5, 1.5])


class _Logits(torch.nn.Module):
    """A stand-in 3-way classifier: the logits are the current step's observation times (1, -1, 0)."""

    window = 2
    net = SimpleNamespace(outputs=3)

    def forward(self, window: torch.Tensor) -> torch.Tensor:
        return window[:, -1, :1] * torch.tensor([1.0, -1.0, 0.0])


def test_the_member_with_the_largest_mean_logit_acts_the_own_one_first():
    members = [_Constant(float(k)) for k in range(3)]
    policy = ConventionGatedPolicy(members, _Logits())
    policy.reset(2)
    assert policy.latent() is None
    chosen = []
    for observation in ([[5.0], [5.0]], [[-3.0], [2.0]], [[-4.0], [-1.0]]):  # scene 0's logits sum: -3, then -7
        action = policy.act(np.array(observation))
        chosen.append(action[:, 0].tolist())
        policy.observe(np.zeros((2, 1)), action)
    # step 1: no logit counted, the own member (0); step 2: scene 0 has logits (-3, 3, 0): member 1; scene 1 (2, -2, 0):
    # member 0; step 3: scene 0 means (-3.5, 3.5, 0): 1; scene 1 (0.5, -0.5, 0): 0
    assert chosen == [[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]
    np.testing.assert_allclose(policy.latent().sum(-1), 1.0)
    assert all(len(member.observed) == 3 for member in members)  # every member saw every step
    with pytest.raises(ValueError, match="one logit per member"):
        ConventionGatedPolicy(members[:2], _Logits())


def test_with_a_commit_step_the_own_member_acts_until_it_then_the_pick_on_its_window_to_the_end():
    members = [_Constant(float(k)) for k in range(3)]
    policy = ConventionGatedPolicy(members, _Logits(), commit_step=2)
    policy.reset(2)
    chosen = []
    for observation in ([[5.0], [5.0]], [[-3.0], [2.0]], [[-4.0], [1.0]], [[9.0], [-9.0]]):
        action = policy.act(np.array(observation))
        chosen.append(action[:, 0].tolist())
        policy.observe(np.zeros((2, 1)), action)
    # steps 0-1: the own member; step 2's logits: scene 0 (-4, 4, 0): member 1, scene 1 (1, -1, 0): member 0; step 3's
    # logits would pick 0 and 1, but the pick stands
    assert chosen == [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0], [1.0, 0.0]]
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="commit_step"):
            ConventionGatedPolicy(members, _Logits(), commit_step=bad)


def _draws(population, count):
    """``population`` and ``count - 1`` draws of other people beside it, named as draws 1, 2, ... of its spec."""
    draws = [population]
    for k in range(1, count):
        draw = RenamedDraw(population, f"draw{k}", human=other_people)
        draw.spec = dataclasses.replace(population.spec, name=f"{population.spec.name}@{k}")
        draws.append(draw)
    return draws


@pytest.mark.slow  # CI runs it with the slow ones (the default suite's 6-minute budget)
def test_the_conv_gate_keeps_an_rma_param_run_per_draw_and_copied_members_give_the_same_gate(mini_archive, tmp_path):
    from learners.api import get_learner, load_policy, make_config, read_run_info
    from learners.rl.checkpoint import checkpoint_extra
    from learners.rma import RMAParam
    from populations.archive import Population

    population = Population.load(mini_archive)
    draws = _draws(population, 3)
    assert [draw_of(d) for d in draws] == [(population.spec.name, k) for k in range(3)]
    union = PopulationUnion(draws)
    knobs = {**TINY, "adapter_iterations": 2, "gate_own_scenes": 4, "gate_stranger_scenes": 4, "gate_iterations": 5,
             "gate_batch": 16}
    learner = get_learner("conv-gate")(make_config("conv-gate", knobs))
    policy = learner.train(union, str(tmp_path / "gate"))
    assert isinstance(policy, ConventionGatedPolicy) and len(policy.members) == 3

    # members/0 is rma-param on the own draw alone, with the same knobs: the same training log, step for step
    RMAParam(learner.config.rma_config()).train(population, str(tmp_path / "rma"))
    for log in ("log.csv", "adapter_log.csv"):
        assert log_rows(tmp_path / "gate" / "members" / "0" / log) == log_rows(tmp_path / "rma" / log)
    assert read_run_info(str(tmp_path / "gate" / "members" / "2"))[0].name == "rma-param"
    figures = checkpoint_extra(str(tmp_path / "gate" / "gate"))["figures"]
    assert figures["members"] == 3 and figures["windows"] > 0 and 0 <= figures["train_gap_chosen"] <= 1
    loaded = load_policy(str(tmp_path / "gate"))
    assert isinstance(loaded, ConventionGatedPolicy) and loaded.classifier.net.outputs == 3

    # a job's timings reach its members two folders down: their resume points, and their training in its seconds
    from experiments.pipeline import resumed_steps, training_seconds
    from learners.rl.logger import logged_seconds

    assert {"members/0", "members/1", "members/2"} <= set(resumed_steps(str(tmp_path / "gate"))[1])
    members_seconds = sum(logged_seconds(str(tmp_path / "gate" / "members" / str(k) / log))
                          for k in range(3) for log in ("log.csv", "adapter_log.csv"))
    assert training_seconds(str(tmp_path / "gate")) == pytest.approx(
        members_seconds + logged_seconds(str(tmp_path / "gate" / "gate" / "log.csv")))

    # members copied from those runs (draw d's from members/d, a path from the run directory) instead of trained: the
    # same classifier, to the bit
    copied = get_learner("conv-gate")(make_config("conv-gate", {**knobs, "member_runs": "../gate/members/{draw}"}))
    again = copied.train(union, str(tmp_path / "copied"))
    for key, value in again.classifier.state_dict().items():
        assert torch.equal(value, loaded.classifier.state_dict()[key]), key
    # with a commit step: one window per scene and rollout of the own member, the step deployed from the run's config
    committed = get_learner("conv-gate")(make_config("conv-gate", {**knobs, "member_runs": "../gate/members/{draw}",
                                                                   "gate_commit_step": 3}))
    committed.train(union, str(tmp_path / "committed"))
    figures = checkpoint_extra(str(tmp_path / "committed" / "gate"))["figures"]
    assert figures["commit_step"] == 3 and figures["windows"] == COMMIT_ROLLOUTS * 8  # 4 own + 4 strangers' scenes
    assert load_policy(str(tmp_path / "committed")).commit_step == 3
    others = get_learner("conv-gate")(make_config("conv-gate", {**knobs, "member_runs": "../gate/members/{draw}",
                                                                "gate_commit_step": 3, "gate_partner_labels": "others"}))
    others.train(union, str(tmp_path / "others"))  # the own draw's people still get the own member
    assert checkpoint_extra(str(tmp_path / "others" / "gate"))["figures"]["own_people_own_member_best"] == \
        figures["own_people_own_member_best"]
    late = get_learner("conv-gate")(make_config("conv-gate", {**knobs, "member_runs": "../gate/members/{draw}",
                                                              "gate_commit_step": 10_000}))
    with pytest.raises(ValueError, match="past the episode"):
        late.train(union, str(tmp_path / "late"))
    with pytest.raises(ValueError, match="has no \\{draw\\}"):
        get_learner("conv-gate")(make_config("conv-gate", {**knobs, "member_runs": "somewhere"})).train(union, str(tmp_path / "x"))
    with pytest.raises(ValueError, match="several population draws"):
        learner.train(population, str(tmp_path / "alone"))
