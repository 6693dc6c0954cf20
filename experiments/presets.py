"""Presets of the pipeline: which populations, learners, seeds and budgets a ``reproduce`` runs.

``quick`` (the README's default: reacher v1 and itch D1 on the zoo's archives of them, PALM with and
without adaptation, RNN and MLP, 3 seeds), ``smoke`` (seconds; for tests), ``standard`` (the five settings of the mission: the
reacher on its ``reacher-far`` split, itch D1, D2, D3 and bathing; every registered learner and PALM
ablation; 3 seeds; 40 iterations of the quick budget, where the quick preset's learning curves had
flattened; its tables, rerun on the shipped populations with intervals, are docs/results-standard.md) and ``paper`` (the paper's settings and scale, the reacher on ``reacher-far`` with both
co-optimization seeds, every learner and ablation: 200 iterations of 19,200 transitions, 30 passes,
lr 5e-5; days on one machine,
see docs/reproduction.md); ``paper-core`` (the paper's budget on the two settings it reports, the
shipped zoo populations of the reacher (``reacher-far``: the held-out goals opposite the idle hand,
where a robot that ignores the goal gains nothing) and itch D1, PALM with adaptation, RNN and MLP, 3 seeds:
the run that tests the paper's claims, about half a day on 2 cores); ``paper-reacher`` (paper-core's
reacher-far PALM and RNN jobs over 10 seeds, the same jobs for seeds 0-2: run it on a copy of
``records/paper-core`` and only seeds 3-9 train, about an hour a job); ``protocol`` (docs/protocol.md:
replicates of the whole pipeline, seed i trained on population draw i of reacher-far, itch D2 and
bathing (draw 0 the zoo's, draws 1-9 co-optimized anew) and evaluated also with the humans of draw
i + 1: IND, OOD (held-out tasks), OOD-person and OOD-both rows; PALM, RNN, MLP, RMA one-hot and PALM
with latent 16 at the standard budget, 10 replicates, and issue 40's candidates: the task belief
with window 32 and the RNN and MLP trained with every draw's humans but the new people's),
``new-people-screen`` (docs/new-people.md: the GRU and PALM with windows 4, 16 and 32, the task
belief with windows 4 and 32, the MLP, and the RNN and MLP with partner draws on itch D2's draws 0-2, the people of draw i + 1 mod 3 as new people, standard budget) and ``latent-size`` (PALM with
latent 4 and 16 and ``palm-no-pred`` with latent 64 beside the RNN, standard budget, the same zoo
populations: variants are learners with config changes, each a row of its own). A preset
names learners by their registry names; ``learners=None`` means every registered learner (built-in
and plug-in) except the oracle, whose scores are the ``expert`` reference's.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any

from learners.api import get_learner, list_learners
from learners.budgets import PAPER_BUDGET

__all__ = ["DRAW_MARK", "PAPER_PRESET_BUDGET", "Preset", "PRESETS", "STANDARD_BUDGET", "base_spec", "draw_index", "draw_name", "learner_of",
           "extra_populations", "partner_populations", "person_population", "population_spec", "preset_archive", "preset_learners", "preset_populations", "preset_spec",
           "preset_specs"]

#: the standard preset's budget: 40 iterations of the quick budget (where its learning curves had flattened)
STANDARD_BUDGET: dict[str, Any] = {"iterations": 40, "num_envs": 32, "epochs": 4, "minibatches": 8, "checkpoint_every": 10,
                                   "adapter_iterations": 20}

#: the paper presets' budget: the paper's (``learners.budgets.PAPER_BUDGET``), a checkpoint every 10 iterations
PAPER_PRESET_BUDGET: dict[str, Any] = {**PAPER_BUDGET, "checkpoint_every": 10}


@dataclass(frozen=True)
class Preset:
    specs: tuple[str, ...]  #: population specs to build and evaluate on
    learners: tuple[str, ...] | None = ("palm", "rnn", "mlp")  #: learners trained per spec (None: all registered but the oracle)
    seeds: tuple[int, ...] = (0, 1, 2)  #: training seeds per learner
    learner_config: dict[str, Any] = field(default_factory=dict)  #: overrides of every learner's config
    spec_learner_config: dict[str, dict[str, Any]] = field(default_factory=dict)  #: per-spec overrides on top
    eval_episodes: int = 2  #: evaluation episodes per member
    adapt_members: int | None = None  #: OOD members adapted to per seed (None: all)
    #: the evaluation plan's adapters (``learners.adapters``: name -> settings), each run on every job
    #: whose robot it applies to (Algorithm 2 and the online offset: PALM and its ablations)
    adapters: dict[str, dict[str, Any]] = field(default_factory=lambda: {"algorithm2": {}})
    population_overrides: dict[str, Any] = field(default_factory=dict)  #: changes to every spec's co-opt budget
    spec_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)  #: per-spec field changes (e.g. seeds)
    archives: dict[str, str] = field(default_factory=dict)  #: specs evaluated on an archive already built (``zoo:NAME`` or a path) instead of building them
    variants: dict[str, tuple[str, dict[str, Any]]] = field(default_factory=dict)  #: extra rows: label -> (learner, its config changes), run as learners of their own
    #: replicates of the whole pipeline: seed i trains on population draw i of each spec (``SPEC@i``,
    #: co-optimization seed i; draw 0 is the spec's archive where ``archives`` names one) and is also
    #: evaluated on the humans of draw i + 1 (mod the seeds): the OOD-person and OOD-both splits
    draws: bool = False
    #: labels (learners or variants) that train with the humans of every draw but the one they meet as
    #: new people (docs/new-people.md's candidate 4, more diverse partners); evaluated as the others, on their own draw
    partner_draws: tuple[str, ...] = ()
    #: labels of ``partner_draws`` that train with only N of those draws: the N after the one they meet as new people,
    #: in turn (replicate i with draws i + 2, ..., i + N + 1 mod n): what the number of training draws is worth
    partner_counts: dict[str, int] = field(default_factory=dict)
    #: labels of ``partner_draws`` that also train with E further co-optimization draws of the spec (seeds n, ...,
    #: n + E - 1 for n replicates): built like the others, never a replicate, never anyone's new people
    partner_extra_draws: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        # a per-spec setting keyed by a spec the preset does not run would be silently ignored
        for what in ("spec_overrides", "archives", "spec_learner_config"):
            unknown = sorted(set(getattr(self, what)) - set(self.specs))
            if unknown:
                raise ValueError(f"Preset.{what} names specs {unknown} that the preset does not run; its specs are {list(self.specs)}")
        if self.draws and (tuple(self.seeds) != tuple(range(len(self.seeds))) or len(self.seeds) < 2):
            raise ValueError(f"Preset.draws: expected seeds 0, 1, ..., n - 1 with n >= 2 (seed i on draw i), got {list(self.seeds)}")
        if self.partner_draws or self.partner_counts or self.partner_extra_draws:
            self._check_partner_draws()
        named = (*(self.learners or ()), *self.variants)
        alone = sorted(label for label in named if label not in self.partner_draws
                       and get_learner(self.variants[label][0] if label in self.variants else label).needs_partners)
        if alone:
            raise ValueError(f"Preset: {alone} train only with partner draws' humans; expected them in partner_draws")

    def _check_partner_draws(self) -> None:
        """A label the preset does not train would silently train nothing with partners; partners need a third draw."""
        labels = set(self.variants) | set(self.learners if self.learners is not None else list_learners())
        for what in ("partner_counts", "partner_extra_draws"):
            outside = sorted(set(getattr(self, what)) - set(self.partner_draws))
            if outside:
                raise ValueError(f"Preset.{what} names {outside}, which are not among partner_draws")
        for label, extra in self.partner_extra_draws.items():
            if isinstance(extra, bool) or not isinstance(extra, int) or extra < 1:
                raise ValueError(f"Preset.partner_extra_draws[{label!r}]: expected a positive int (further draws), got {extra!r}")
        unknown = sorted(set(self.partner_draws) - labels)
        if unknown:
            raise ValueError(f"Preset.partner_draws names {unknown}, which the preset does not train; expected some of {sorted(labels)}")
        if not self.draws or len(self.seeds) < 3:
            raise ValueError(f"Preset.partner_draws {list(self.partner_draws)}: expected draws with at least 3 seeds (a draw to train on "
                             f"beside the replicate's own and the one it meets as new people), got draws={self.draws}, seeds {list(self.seeds)}")
        others = len(self.seeds) - 2
        for label, count in self.partner_counts.items():
            if isinstance(count, bool) or not isinstance(count, int) or not 1 <= count <= others:
                raise ValueError(f"Preset.partner_counts[{label!r}]: expected an int in [1, {others}] (the draws but a "
                                 f"replicate's own and its new people's), got {count!r}")


STANDARD_SPECS = ("reacher-far", "itch-d1", "itch-d2", "itch-d3", "bathing")  # reacher-far: its split passes the margin rule per run
#: the protocol's settings with headroom (docs/protocol.md: itch D1's seeds spread too far, nothing learns D3)
PROTOCOL_SPECS = ("reacher-far", "itch-d2", "bathing")
# candidate 24's rows: the own draw's share of phase 1's scenes (percent) -> ``partner_scenes`` with 9 training draws;
# 11 (0.99: a ninth to 0.001) is the default share drawn by the weighted path, a control of the scene draws' noise
_OWN_SHARE_ROWS = {11: 0.99, 20: 0.5, 25: 0.375, 50: 0.125}
#: candidate 21b's knobs (``reward-posterior-m32-partners-s2``), which candidates 24-28 change
_S2_KNOBS: dict[str, Any] = {"window": 32, "policy_memory": 64, "reward_tasks": 1152, "reward_sigma": 0.002}
# candidate 27's rows: training draws beside the own one -> the partner's ``partner_scenes`` weight that keeps the own
# people a quarter of the scenes (-own25's share with 8: 1 / (1 + 8 x 0.375))
_PARTNER_COUNT_ROWS = {4: 0.75, 2: 1.5}
# candidate 28's row: -own25 with 10 further co-optimization draws beside the 8 others, the own people a quarter
# of the scenes (1 / (1 + 18 / 6))
_EXTRA_DRAWS_ROW = ("reward-posterior-m32-partners-s2-own25-x10", 10, 1 / 6)
#: the A/A control of one training's noise: -own25 with its training's streams salted (docs/new-people-partners.md)
_AA_ROW = "reward-posterior-m32-partners-s2-own25-aa1"
# candidate 25's rows: suffix -> (the own people's share as in _OWN_SHARE_ROWS, or None for 21b's; the human bias's
# sigma; other trainer knobs); candidate 26's: half the episodes biased, their expert labels weighted 1 or 0
_BIAS_ROWS = {"-b12": (None, 0.12, {}), "-own25-b12": (25, 0.12, {}), "-own25-b18": (25, 0.18, {}),
              "-own25-b24": (25, 0.24, {}), "-own25-b12-h50": (25, 0.12, {"biased_share": 0.5}),
              "-own25-b12-h50-bc0": (25, 0.12, {"biased_share": 0.5, "biased_bc": 0.0})}

PRESETS = {
    "quick": Preset(  # 60 iterations: the learning curves of a 100-iteration run had flattened by 30-60
        specs=("reacher", "itch-d1"),
        # the zoo's archives are these specs' builds, byte for byte (weights compared 2026-12-20); `reproduce
        # --build-populations` co-optimizes them instead (the spec override below keeps that build the zoo's)
        archives={"reacher": "zoo:reacher", "itch-d1": "zoo:itch-d1"},
        learner_config={"iterations": 60, "num_envs": 32, "epochs": 4, "minibatches": 8, "checkpoint_every": 20},
        adapters={"algorithm2": {}, "online-offset": {}},  # PALM's within-episode adaptation too: palm+online rows
        spec_overrides={"reacher": {"seeds": (0,)}},
    ),
    "smoke": Preset(  # for tests: the tiny itch population, a few iterations, one seed
        specs=("itch-mini",),
        seeds=(0,),
        learner_config={"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1},
        adapters={"algorithm2": {"episodes": 2}, "online-offset": {}},
        eval_episodes=1,
        adapt_members=1,
    ),
    "standard": Preset(  # every setting, every learner and ablation, 3 seeds: see docs/reproduction.md for its time
        specs=STANDARD_SPECS,
        learners=None,
        learner_config=STANDARD_BUDGET,
        # the shipped builds, each judged by the margin rule per run: a rebuild on another machine kind is
        # another draw (itch D2 rebuilt on an AMD CPU: 0.59 of the train margin, the shipped draw 0.82)
        archives={name: f"zoo:{name}" for name in STANDARD_SPECS},
        adapt_members=6,
    ),
    "paper": Preset(  # the paper's settings and budget; every learner and ablation, as the standard preset
        specs=("reacher-far", "itch-d1", "itch-d2", "itch-d3"),
        learners=None,
        spec_overrides={"reacher-far": {"seeds": (0, 1)}},  # the reacher spec's two seeds, as the paper preset had
        learner_config=PAPER_PRESET_BUDGET,
        eval_episodes=5,
    ),
    "paper-core": Preset(  # the paper's claims at its budget: the zoo's reacher-far and itch D1 (the quick preset's runs)
        specs=("reacher-far", "itch-d1"),
        learner_config=PAPER_PRESET_BUDGET,
        archives={"reacher-far": "zoo:reacher-far", "itch-d1": "zoo:itch-d1"},
        eval_episodes=5,
    ),
    "paper-reacher": Preset(  # the paper's PALM - RNN claim on reacher-far at its budget, 10 seeds (paper-core's 0-2 and 7 more)
        specs=("reacher-far",),
        learners=("palm", "rnn"),
        seeds=tuple(range(10)),
        learner_config=PAPER_PRESET_BUDGET,
        archives={"reacher-far": "zoo:reacher-far"},
        eval_episodes=5,
    ),
    "protocol": Preset(  # docs/protocol.md: 10 replicates of the whole pipeline on the settings with headroom
        specs=PROTOCOL_SPECS,
        learners=("palm", "rnn", "mlp", "rma-onehot"),
        # the new-people candidates that passed their screen (docs/new-people.md): the task belief, the posterior
        # under a human model, and the GRU, the MLP and the posterior trained with every draw's humans but the new people's
        variants={"palm-z16": ("palm", {"latent_dim": 16}), "belief-w32": ("belief", {"window": 32}),
                  "rnn-w32": ("rnn", {"window": 32}),  # the long-window GRU: the control issue 40's targets name
                  "rnn-partners": ("rnn", {}), "mlp-partners": ("mlp", {}), "bayes": ("bayes", {}), "bayes-partners": ("bayes", {}),
                  "bayes-runs-partners": ("bayes", {"conventions": 0, "convention_labels": True}),  # one convention per partner run
                  "rnn-partners-rl": ("rnn", {"partner_bc": 0.0}),  # partners teach by reward only, the own expert by imitation
                  "gate": ("gate", {}),  # the GRU with its own people, the GRU with partners with strangers
                  "gate-return": ("gate", {"gate_labels": "return"}),  # the gate choosing the GRU that scores more
                  "gate-return-w32": ("gate", {"gate_labels": "return", "window": 32}),  # the same between GRUs of 32 steps
                  "rma-param": ("rma-param", {}),  # RMA's policy at the true task, its adapter fitted with its own people
                  # RMA's policy with its own people at the true task, its adapter reading the task with every draw's people
                  "rma-adapter-partners": ("rma-param", {"adapter_people": "partners"}),
                  "rma-gate": ("rma-gate", {}),  # that policy read by either adapter, chosen per scene by which scores more
                  "rma-teacher": ("rma-teacher", {}),  # that policy on the true task: a bound on any reader, not a robot
                  # the same trained with every draw's people but the new people's: the bound of candidate 19b's reader
                  "rma-teacher-partners": ("rma-teacher", {}),
                  # the same with a GRU over the last 32 steps beside the true task: a policy that may tell the partners'
                  # conventions apart as it plays (the bound of a many-convention policy), and with its own people alone
                  "rma-teacher-m32-partners": ("rma-teacher", {"window": 32, "policy_memory": 64}),
                  "rma-teacher-m32": ("rma-teacher", {"window": 32, "policy_memory": 64}),
                  # the many-convention bound with a wider policy (256 units for 100): is capacity what limits it?
                  "rma-teacher-m32-partners-h256": ("rma-teacher", {"window": 32, "policy_memory": 64, "policy_hidden": 256}),
                  # candidate 21: those policies acting on the itch and C_H read from the shared reward (1152 itches: 1 cm apart)
                  "reward-posterior-m32-partners": ("reward-posterior", {"window": 32, "policy_memory": 64, "reward_tasks": 1152}),
                  "reward-posterior-m32": ("reward-posterior", {"window": 32, "policy_memory": 64, "reward_tasks": 1152}),
                  # candidate 21b: the partners' one with the likelihood's noise at the itch model's error (2 mm), not the reacher's 5
                  "reward-posterior-m32-partners-s2": ("reward-posterior", dict(_S2_KNOBS)),
                  # candidate 21c: the same trained twice as long (the policy meets 9 draws' conventions in the budget of one)
                  "reward-posterior-m32-partners-s2-i80": ("reward-posterior", {**_S2_KNOBS, "iterations": 80}),
                  # candidate 22: 21b with phase 1 trained on the posterior it reads (as deployed), not the true task
                  "reward-posterior-m32-partners-s2-rt": ("reward-posterior", {**_S2_KNOBS, "reward_in_training": True}),
                  # candidate 23: 21b acting on the posterior's mode (a task it trained on), not its mean
                  "reward-posterior-m32-partners-s2-mode": ("reward-posterior", {**_S2_KNOBS, "reward_estimate": "mode"}),
                  # candidate 24: 21b with its own draw's people a fifth, a quarter, or half, of phase 1's scenes (a ninth by default)
                  **{f"reward-posterior-m32-partners-s2-own{share}": ("reward-posterior", {**_S2_KNOBS, "partner_scenes": weight})
                     for share, weight in _OWN_SHARE_ROWS.items()},
                  # candidate 25: 21b and -own25 with each training episode's human biased (sigma 0.12: the spread of the
                  # 10 itch D2 draws' humans' mean actions, docs/new-people-reward.md; 0.18 and 0.24 its doses)
                  **{f"reward-posterior-m32-partners-s2{suffix}": ("reward-posterior", {
                      **_S2_KNOBS, **({} if share is None else {"partner_scenes": _OWN_SHARE_ROWS[share]}),
                      "human_action_bias": bias, **other})
                     for suffix, (share, bias, other) in _BIAS_ROWS.items()},
                  # candidate 27: -own25 with 4 or 2 of the 8 other training draws (partner_counts), the own share kept
                  **{f"reward-posterior-m32-partners-s2-own25-p{count}": ("reward-posterior", {**_S2_KNOBS, "partner_scenes": weight})
                     for count, weight in _PARTNER_COUNT_ROWS.items()},
                  # candidate 28: -own25 with 10 further draws' people too (partner_extra_draws), the own share kept
                  _EXTRA_DRAWS_ROW[0]: ("reward-posterior", {**_S2_KNOBS, "partner_scenes": _EXTRA_DRAWS_ROW[2]}),
                  # the A/A control: -own25 as it is but for its training's streams (``stream``), its evaluation's the same
                  _AA_ROW: ("reward-posterior", {**_S2_KNOBS, "partner_scenes": _OWN_SHARE_ROWS[25], "stream": 1}),
                  # its readers reading the last 32 steps instead of 4
                  "rma-param-w32": ("rma-param", {"window": 32}),
                  "rma-adapter-partners-w32": ("rma-param", {"window": 32, "adapter_people": "partners"}),
                  # its readers fitted 5x as long (phase 2's loss still falls at the standard 20 iterations), and the gate between them
                  "rma-param-a100": ("rma-param", {"adapter_iterations": 100}),
                  "rma-adapter-partners-a100": ("rma-param", {"adapter_iterations": 100, "adapter_people": "partners"}),
                  "rma-gate-a100": ("rma-gate", {"adapter_iterations": 100}),
                  # the same gate asking whose person it sees (own people: the own reader, at any goal), not which scores more
                  "rma-gate-people-a100": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "people"}),
                  # both classifiers: every draw's reader acts only where both call for it (the own people's reader elsewhere)
                  "rma-gate-both-a100": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "both"}),
                  # candidate 14: the same, with the GRU of 32 steps trained with every draw's people as the strangers' member
                  "rma-gate-both-a100-gru32": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "both",
                                                            "strangers_member": "gru", "strangers_window": 32}),
                  # candidate 16: the same gate, its strangers' member the training draw's phase-1 policy that does best with the
                  # other draws' people on the true task, read by an adapter fitted with every draw's people
                  "rma-gate-both-a100-transfer": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "both",
                                                               "strangers_member": "transferable"}),
                  # candidate 17: candidate 16 with its threshold picked in the job on a fold of training tasks and a held-out
                  # draw; -c16: its members and classifiers copied from candidate 16's job of the same draw in the same OUT
                  "rma-gate-both-a100-transfer-fold": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "both",
                                                                    "strangers_member": "transferable",
                                                                    "gate_threshold_from": "task-fold"}),
                  # candidate 14's gate with its threshold picked so; -c14: its members and classifiers copied from its jobs
                  "rma-gate-both-a100-gru32-fold": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "both",
                                                                 "strangers_member": "gru", "strangers_window": 32,
                                                                 "gate_threshold_from": "task-fold"}),
                  "rma-gate-both-a100-gru32-fold-c14": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "both",
                                                                     "strangers_member": "gru", "strangers_window": 32,
                                                                     "gate_threshold_from": "task-fold",
                                                                     "start_from": "../rma-gate-both-a100-gru32-s{seed}"}),
                  "rma-gate-both-a100-transfer-fold-c16": ("rma-gate", {"adapter_iterations": 100, "gate_labels": "both",
                                                                        "strangers_member": "transferable",
                                                                        "gate_threshold_from": "task-fold",
                                                                        "start_from": "../rma-gate-both-a100-transfer-s{seed}"}),
                  # candidate 18: candidate 16's members, the own one reading the task as a posterior under the own draw's human
                  # networks, whose fit gates it; -c16: the members copied from candidate 16's job of the same draw in the same OUT
                  "known-people-gate": ("known-people-gate", {"adapter_iterations": 100}),
                  "known-people-gate-c16": ("known-people-gate", {"adapter_iterations": 100,
                                                                  "member_run": "../rma-gate-both-a100-transfer-s{seed}"}),
                  # candidate 19: rma-teacher's policy acting on the task and C_H read from the shared reward
                  "reward-posterior": ("reward-posterior", {}),
                  # candidate 19b: the same, its phase 1 trained with the people of every training draw (a partner_draws row)
                  "reward-posterior-partners": ("reward-posterior", {}),
                  # candidate 20: candidate 18's gate, its own member on the own networks' reading, its strangers' member 19b's;
                  # -c19: both members copied from candidates 19's and 19b's jobs of the same draw in the same OUT
                  "known-people-reward-gate-c19": ("known-people-reward-gate", {"own_run": "../reward-posterior-s{seed}",
                                                                                "strangers_run": "../reward-posterior-partners-s{seed}"}),
                  # candidate 15: one RMA robot (its own people's reader, fitted 5x as long) per draw it trains with, and a
                  # classifier by return picking one per scene; -c14, for a screen: the members copied from candidate 14's
                  # jobs in the same OUT (its own/ members: rma-param-a100 of draw k, seed k; the replicates share them)
                  "conv-gate-a100": ("conv-gate", {"adapter_iterations": 100}),
                  "conv-gate-c14": ("conv-gate", {"adapter_iterations": 100,
                                                  "member_runs": "../../{spec}@{draw}/rma-gate-both-a100-gru32-s{draw}/own"}),
                  # candidate 15b: the same members, the own one acting 16 steps, then the classifier's one pick on that window
                  "conv-gate-c14-k16": ("conv-gate", {"adapter_iterations": 100, "gate_commit_step": 16,
                                                      "member_runs": "../../{spec}@{draw}/rma-gate-both-a100-gru32-s{draw}/own"}),
                  # candidate 15c: the same, a partner draw's person labelled by the best member but their own draw's
                  "conv-gate-c14-k16-others": ("conv-gate", {"adapter_iterations": 100, "gate_commit_step": 16,
                                                             "gate_partner_labels": "others",
                                                             "member_runs": "../../{spec}@{draw}/rma-gate-both-a100-gru32-s{draw}/own"}),
                  # the reader of every draw's people, whose loss stops falling at about 0.1: fitted 15x as long, or 4x as wide
                  "rma-adapter-partners-a300": ("rma-param", {"adapter_iterations": 300, "adapter_people": "partners"}),
                  "rma-adapter-partners-h256-a100": ("rma-param", {"adapter_iterations": 100, "adapter_hidden": 256,
                                                                   "adapter_people": "partners"})},
        partner_draws=("rnn-partners", "mlp-partners", "bayes-partners", "bayes-runs-partners", "rnn-partners-rl", "gate",
                       "gate-return", "gate-return-w32", "rma-adapter-partners", "rma-gate", "rma-adapter-partners-w32",
                       "rma-adapter-partners-a100", "rma-gate-a100", "rma-gate-people-a100", "rma-gate-both-a100", "rma-gate-both-a100-gru32",
                       "rma-gate-both-a100-transfer", "rma-gate-both-a100-transfer-fold", "rma-gate-both-a100-transfer-fold-c16",
                       "rma-gate-both-a100-gru32-fold", "rma-gate-both-a100-gru32-fold-c14", "known-people-gate", "known-people-gate-c16",
                       "conv-gate-a100", "conv-gate-c14", "reward-posterior-partners", "rma-teacher-partners", "rma-teacher-m32-partners",
                       "reward-posterior-m32-partners", "reward-posterior-m32-partners-s2",
                       "reward-posterior-m32-partners-s2-i80", "reward-posterior-m32-partners-s2-rt",
                       "reward-posterior-m32-partners-s2-mode", "rma-teacher-m32-partners-h256",
                       *(f"reward-posterior-m32-partners-s2-own{share}" for share in _OWN_SHARE_ROWS),
                       *(f"reward-posterior-m32-partners-s2{suffix}" for suffix in _BIAS_ROWS),
                       *(f"reward-posterior-m32-partners-s2-own25-p{count}" for count in _PARTNER_COUNT_ROWS), _EXTRA_DRAWS_ROW[0],
                       _AA_ROW,
                       "known-people-reward-gate-c19",
                       "conv-gate-c14-k16", "conv-gate-c14-k16-others", "rma-adapter-partners-a300", "rma-adapter-partners-h256-a100"),
        partner_counts={f"reward-posterior-m32-partners-s2-own25-p{count}": count for count in _PARTNER_COUNT_ROWS},
        partner_extra_draws={_EXTRA_DRAWS_ROW[0]: _EXTRA_DRAWS_ROW[1]},
        seeds=tuple(range(10)),
        learner_config=STANDARD_BUDGET,
        archives={name: f"zoo:{name}" for name in PROTOCOL_SPECS},  # draw 0; draws 1-9 are built
        adapt_members=6,
        draws=True,
    ),
    "new-people-screen": Preset(  # docs/new-people.md: the candidates' screens (1: longer memory; 2: the task belief;
        # 3: the posterior under a human model; 4: more partners), the MLP as the floor
        specs=("itch-d2",),
        learners=("rnn", "palm", "mlp", "belief", "bayes"),
        variants={**{f"{name}-w{window}": (name, {"window": window}) for name in ("rnn", "palm") for window in (16, 32)},
                  "belief-w32": ("belief", {"window": 32}), "rnn-partners": ("rnn", {}), "mlp-partners": ("mlp", {}),
                  "bayes-partners": ("bayes", {}), "bayes-c2-partners": ("bayes", {"conventions": 2}),
                  "bayes-c2l-partners": ("bayes", {"conventions": 2, "convention_labels": True})},
        # candidate 4 (and candidate 3 with it: one model of every partner, a mixture of one convention per
        # partner draw, or one fitted to each draw's people): trained with draws i and i + 2, meeting draw i + 1
        partner_draws=("rnn-partners", "mlp-partners", "bayes-partners", "bayes-c2-partners", "bayes-c2l-partners"),
        seeds=(0, 1, 2),
        learner_config=STANDARD_BUDGET,
        archives={"itch-d2": "zoo:itch-d2"},  # draw 0; draws 1 and 2 ship in the zoo
        draws=True,
    ),
    "latent-size": Preset(  # issue 22's diagnostic: is PALM's 4-number latent what holds it behind the GRU?
        specs=("reacher-far", "itch-d1"),
        learners=("palm", "rnn"),
        variants={"palm-z16": ("palm", {"latent_dim": 16}), "palm-no-pred-z64": ("palm-no-pred", {"latent_dim": 64})},
        learner_config=STANDARD_BUDGET,
        archives={"reacher-far": "zoo:reacher-far", "itch-d1": "zoo:itch-d1"},
        adapt_members=6,
    ),
}


DRAW_MARK = "@"  #: population draw i of spec S is named ``S@i``


def draw_name(spec_name: str, draw: int) -> str:
    """The name of population draw ``draw`` of spec ``spec_name``."""
    return f"{spec_name}{DRAW_MARK}{draw}"


def draw_index(population: str) -> int:
    """Which draw of its spec a population is (a spec's own archive: 0)."""
    return int(population.split(DRAW_MARK, 1)[1]) if DRAW_MARK in population else 0


def base_spec(population: str) -> str:
    """The spec a population (a spec, or one of its draws) was drawn from."""
    return population.split(DRAW_MARK, 1)[0]


def preset_populations(preset: Preset, spec_names: tuple[str, ...], out: str) -> dict[str, str]:
    """{population name: archive directory} a run of ``preset`` over ``spec_names`` evaluates on: each
    spec's archive, or with ``preset.draws`` each of its draws' (draw 0 the named archive, if any;
    a draw the zoo ships from the zoo, the others built under ``out/populations``)."""
    if not preset.draws:
        return {s: preset_archive(preset, s, out) for s in spec_names}
    return {draw_name(s, i): _draw_archive(preset, s, i, out) for s in spec_names for i in preset.seeds}


def extra_populations(preset: Preset, spec_names: tuple[str, ...], labels: tuple[str, ...], out: str) -> dict[str, str]:
    """{population name: archive directory} of the further draws (``preset.partner_extra_draws``) the rows
    ``labels`` train with on ``spec_names``: draws n, n + 1, ... after the n replicates', built under ``out``."""
    extra = max((preset.partner_extra_draws.get(label, 0) for label in labels), default=0)
    n = len(preset.seeds)
    return {draw_name(s, n + k): _draw_archive(preset, s, n + k, out) for s in spec_names for k in range(extra)}


def _draw_archive(preset: Preset, spec_name: str, draw: int, out: str) -> str:
    """Draw 0: the preset's archive of the spec; a draw the zoo ships: its archive there; else built under ``out``."""
    from populations.zoo import ZOO_DRAWS, zoo_path

    if draw == 0 and spec_name in preset.archives:
        return preset_archive(preset, spec_name, out)
    name = draw_name(spec_name, draw)
    return zoo_path(name) if name in ZOO_DRAWS else os.path.abspath(os.path.join(out, "populations", name))


def person_population(preset: Preset, population: str, seed: int) -> str | None:
    """The draw whose humans seed ``seed`` on ``population`` meets as new people: the next draw (None
    without draws)."""
    if not preset.draws:
        return None
    return draw_name(base_spec(population), (seed + 1) % len(preset.seeds))


def partner_populations(preset: Preset, population: str, seed: int, label: str | None = None) -> tuple[str, ...]:
    """The other draws whose humans seed ``seed``'s row ``label`` trains with beside its own (a label of
    ``preset.partner_draws``), in the order of their seeds: every draw of the spec but its own and the one it meets
    as new people, or the ``preset.partner_counts[label]`` of them that follow the latter in turn; then the
    ``preset.partner_extra_draws[label]`` further draws (:func:`extra_populations`)."""
    n = len(preset.seeds)
    count = preset.partner_counts.get(label, n - 2) if label is not None else n - 2
    chosen = {(seed + 2 + k) % n for k in range(count)}  # after its own draw and its new people's (seed + 1)
    extra = preset.partner_extra_draws.get(label, 0) if label is not None else 0
    return (tuple(draw_name(base_spec(population), k) for k in preset.seeds if k in chosen)
            + tuple(draw_name(base_spec(population), n + k) for k in range(extra)))


def population_spec(preset: Preset, population: str):
    """The spec a population of a preset is built from: the spec as the preset changes it, and for a
    draw its own co-optimization seed and name."""
    spec = preset_spec(preset, base_spec(population))
    if DRAW_MARK in population:
        spec = dataclasses.replace(spec, name=population, seeds=(draw_index(population),))
    return spec


def preset_learners(preset: Preset) -> tuple[str, ...]:
    """The labels of the learners a preset trains (from the registry when it names none), then its variants'."""
    named = (tuple(preset.learners) if preset.learners is not None
             else tuple(n for n in list_learners() if n != "oracle" and not get_learner(n).needs_partners))
    return named + tuple(label for label in preset.variants if label not in named)


def preset_specs(preset: Preset, chosen: tuple[str, ...] | None = None) -> tuple[str, ...]:
    """The populations a run of ``preset`` covers: ``chosen`` (some of the preset's, in the preset's
    order), or all of them. A name the preset does not run is an error, not an empty run."""
    if chosen is None:
        return tuple(preset.specs)
    if not chosen:
        raise ValueError(f"specs: none given; expected some of {list(preset.specs)}")
    unknown = sorted(set(chosen) - set(preset.specs))
    if unknown:
        raise ValueError(f"specs: {unknown} not among the preset's; expected some of {list(preset.specs)}")
    return tuple(s for s in preset.specs if s in chosen)


def learner_of(preset: Preset, label: str) -> tuple[str, dict[str, Any]]:
    """The registered learner a preset's label trains, and the config changes its variant makes."""
    if label in preset.variants:
        name, changes = preset.variants[label]
        return name, dict(changes)
    return label, {}


def preset_archive(preset: Preset, name: str, out: str) -> str:
    """Where the population of spec ``name`` is: the archive the preset names, or ``out/populations/name``
    (built there when missing)."""
    from populations.zoo import resolve_population

    if name in preset.archives:
        return os.path.abspath(resolve_population(preset.archives[name]))
    return os.path.abspath(os.path.join(out, "populations", name))


def preset_spec(preset: Preset, name: str):
    """The spec ``name`` as the preset changes it."""
    from populations.builtin_specs import load_spec

    spec = load_spec(name)
    if preset.population_overrides:
        spec = dataclasses.replace(spec, coopt=dataclasses.replace(spec.coopt, **preset.population_overrides))
    if name in preset.spec_overrides:
        spec = dataclasses.replace(spec, **preset.spec_overrides[name])
    return spec
