"""The ``conv-gate`` learner (docs/new-people-conventions.md's candidate 15): one RMA robot per draw it
trains with, and a classifier of the robot's history that picks, per scene, the one that will score most.

A new person acts by a convention of their own draw, which misleads a robot of another draw; but for
nearly every new person one of the training draws' robots, given the task, does about as well as the
person's own (docs/new-people-conventions.md). So the gate keeps one robot per draw and chooses:

- ``members/0`` .. ``members/K-1``: ``rma-param`` (this config's RMA knobs, read by its own people's
  adapter) trained with the people of the union's k-th draw alone (0: the own draw), at this config's
  seed, so ``members/0`` is the network the ``rma-param`` learner trains on the own draw;
- ``gate/``: a K-way classifier (:class:`~learners.gate.familiarity.FamiliarityClassifier` with K
  logits) of the last ``gate_window`` steps, fitted on the scenes of the two-member gate's data (the
  own draw's train people and the partner draws'), each scene played by every member from the same
  start. A window's label is the member that scored most on its scene, and windows are drawn in
  proportion to the return a blind pick would lose there (the best member's return minus the members'
  mean), so the fit minimizes the return its choice loses. Windows come from every member's play (the
  gate sees the history of whichever member acts), every ``KEEP_EVERY * K / 2``-th step, so the data
  has the two-member gate's size.

Deployed (:class:`ConventionGatedPolicy`), the logits are averaged over the episode's steps after the
first and the member with the largest mean acts; at the first step, before any of the person's actions
is in the window, the own member acts. Every member sees every step. The latent that ``play`` shows is
the softmax of the mean logits: how much the gate favours each draw's robot.

With ``gate_commit_step`` k > 0 (candidate 15b) the gate chooses once: the own member acts for the first
k steps, the classifier reads the window of step k and the member it picks acts to the episode's end.
Its data are then the windows of step k in the own member's play (the window a deployed gate reads, on
``COMMIT_ROLLOUTS`` rollouts of the data's scenes), each labelled by the member that scored most with
that person on average over the person's scenes (weighted by what a blind pick loses there), since which
robot suits a person is the person's, not the start's.

With ``gate_partner_labels="others"`` (candidate 15c) a partner draw's person is labelled by the best
member but their own draw's, the choice a new person poses (their draw has no member), so the classifier
learns to pick for people whose own convention it does not hold; the own draw's people keep the own member.

``member_runs`` copies the members from other runs instead of training them: ``member_runs.format(spec=S,
draw=d)`` for the union's draw of index d among the draws of spec S (a run trained with that draw's people
alone, e.g. a protocol job's ``rma-param-a100`` run; a relative path is taken from the gate's run directory,
so a preset's job ``OUT/runs/S@i/LABEL-si`` reaches the other jobs of ``OUT`` by ``../../S@{draw}/...``). It is for screens that reuse a protocol's trained members: then
the replicates share members, and their intervals are not those of independent replicates.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from assistive_marl.files import copy_folder
from assistive_marl.randomness import derive_seed
from learners.api import HumanPopulation, Learner, load_policy, matching_run, read_run_info, register_learner, write_run_info
from learners.gate import GATE, GateKnobs
from learners.gate.familiarity import (KEEP_EVERY, FamiliarityClassifier, _play, _scenes, adam_fit, load_familiarity,
                                       new_classifier, save_classifier)
from learners.gate.members import MemberGate
from learners.mixed_draws import union_draws
from learners.trainer import training_seed
from learners.policy import TrainedPolicy
from learners.rl.knobs import knob
from learners.rl.rows import by_blocks
from learners.rma import RMAConfig, RMAParam

logger = logging.getLogger(__name__)

__all__ = ["ConventionGateConfig", "ConventionGateLearner", "ConventionGatedPolicy", "best_member_labels",
           "fit_conventions", "person_labels", "without_own_draws"]

COMMIT_ROLLOUTS = 4  #: with a commit step: the own member's rollouts of the data's scenes whose step-k windows it is fitted on
MEMBERS = "members"  #: the run directory's folder of the members, one sub-folder per draw: 0 (own), 1, ...
DRAW_MARK = "@"  #: a draw's population is named SPEC@i (draw 0: the spec's own name)


@dataclasses.dataclass
class ConventionGateConfig(GateKnobs, RMAConfig):
    """RMA's knobs (every member uses them) and the classifier's (it is fitted by return)."""

    gate_labels: str = knob("return", choices=("return",))  #: by return only: the member that scored most
    #: copy the members from these runs instead of training them (a template with {draw}); empty: train them
    member_runs: str = ""
    #: 0: the member with the largest mean logit so far acts; k: the own member acts k steps, then the pick on step k's window
    gate_commit_step: int = knob(0, low=0)
    #: a partner draw's person labelled by the best of all members ("any") or of all but their own draw's ("others": as a new person's)
    gate_partner_labels: str = knob("any", choices=("any", "others"))

    def rma_config(self) -> RMAConfig:
        """This config's RMA knobs and trainer settings, as the ``rma-param`` learner's config."""
        return RMAConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(RMAConfig)})


def draw_of(population: Any) -> tuple[str, int]:
    """(spec, index) of a population among its spec's draws (``SPEC@i``; the spec's own archive: index 0)."""
    name = population.spec.name
    spec, _, index = name.partition(DRAW_MARK)
    return spec, int(index) if index else 0


def best_member_labels(returns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(label, weight) per scene from ``returns`` [members, scenes]: the member that scored most (the
    first of a tie), and what a blind pick loses there (the best return minus the members' mean); a NaN
    return is a member left out of that scene's choice."""
    returns = np.asarray(returns, dtype=np.float64)
    return np.nanargmax(returns, 0), np.nanmax(returns, 0) - np.nanmean(returns, 0)


def without_own_draws(returns: np.ndarray, draws: np.ndarray) -> np.ndarray:
    """``returns`` [members, scenes] with each partner draw's person's own draw's member left out (NaN): scene
    s of draw ``draws[s]`` > 0 (member k is draw k's), so their label is what a person of a draw without a member gets."""
    out = np.array(returns, dtype=np.float64)
    partner = np.flatnonzero(np.asarray(draws) > 0)
    out[np.asarray(draws)[partner], partner] = np.nan
    return out


def _member_returns(config: Any, population: Any, returns: np.ndarray, all_members: Sequence[Any], assign: np.ndarray) -> np.ndarray:
    """The returns the labels read: as played, or (``gate_partner_labels="others"``) :func:`without_own_draws`."""
    if config.gate_partner_labels == "any":
        return returns
    return without_own_draws(returns, np.array([population.draw_index(all_members[i]) for i in assign]))


def person_labels(returns: np.ndarray, person: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(label, weight) per scene from ``returns`` [members, scenes] and each scene's ``person``: the
    :func:`best_member_labels` of the person's mean returns over their scenes, given to each of them."""
    returns = np.asarray(returns, dtype=np.float64)
    people, index = np.unique(person, return_inverse=True)
    means = np.stack([returns[:, index == i].mean(1) for i in range(len(people))], axis=1)  # [members, people] (NaN stays)
    labels, weights = best_member_labels(means)
    return labels[index], weights[index]


def collect_commit_windows(config: Any, population: Any, members: Sequence[Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """As :func:`collect_convention_windows` for a commit step k: the windows of step k in the own member's
    play (``COMMIT_ROLLOUTS`` rollouts), labelled by :func:`person_labels` of every member's returns."""
    all_members, assign, people = _scenes(config, population)
    seed, step = derive_seed(training_seed(config), "gate-rollout", 0), config.gate_commit_step
    played = [_play(population, all_members, member, assign, config.gate_window, seed, at_step=step if k == 0 else -1)
              for k, member in enumerate(members)]  # the others' returns only (step -1: no window kept)
    labels, weights = person_labels(_member_returns(config, population, np.stack([returns for _, returns in played]), all_members, assign), assign)
    got = played[0][0] + [window for r in range(1, COMMIT_ROLLOUTS) for window in _play(
        population, all_members, members[0], assign, config.gate_window, derive_seed(training_seed(config), "gate-rollout", r),
        at_step=step)[0]]
    if not got:
        raise ValueError(f"conv-gate: gate_commit_step {step} is past the episode's last step; expected a step the episodes reach")
    rows = np.concatenate([rows for rows, _ in got])
    return (torch.cat([window for _, window in got]), torch.as_tensor(labels[rows]),
            torch.as_tensor(weights[rows], dtype=torch.float32), torch.as_tensor(people[rows]))


def collect_convention_windows(config: Any, population: Any, members: Sequence[Any]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """(windows [N, w, entry], labels [N], weights [N], people [N]): every scene of the gate's data played by
    every member from the same start (one seed); see the module's doc. ``people``: 1 for the own draw's."""
    all_members, assign, people = _scenes(config, population)
    seed = derive_seed(training_seed(config), "gate-rollout", 0)
    keep_every = max(KEEP_EVERY, KEEP_EVERY * len(members) // 2)
    played = [_play(population, all_members, member, assign, config.gate_window, seed, keep_every) for member in members]
    labels, weights = best_member_labels(_member_returns(config, population, np.stack([returns for _, returns in played]), all_members, assign))
    windows, out_labels, out_weights, owners = [], [], [], []
    for got, _ in played:
        for rows, window in got:
            windows.append(window)
            out_labels.append(torch.as_tensor(labels[rows]))
            out_weights.append(torch.as_tensor(weights[rows], dtype=torch.float32))
            owners.append(torch.as_tensor(people[rows]))
    return torch.cat(windows), torch.cat(out_labels), torch.cat(out_weights), torch.cat(owners)


def fit_conventions(config: Any, population: Any, members: Sequence[Any], directory: str) -> FamiliarityClassifier:
    """Collect the data with the trained ``members``, fit the K-way classifier by weighted cross-entropy
    with Adam, save it in ``directory`` (its fit's figures in the checkpoint's ``extra``)."""
    started = time.perf_counter()
    collect = collect_commit_windows if config.gate_commit_step else collect_convention_windows
    windows, labels, weights, people = collect(config, population, members)
    if not weights.sum() > 0:  # no return at stake anywhere (members alike): every pick is as good; ties go to the own member
        logger.warning("conv-gate: every member scored the same on every scene of its classifier's data; fitting it to "
                       "the ties' label (the own member) on every window")
        weights = torch.ones_like(weights)
    collected = time.perf_counter()
    classifier = new_classifier(config, windows, outputs=len(members))
    batches = torch.Generator().manual_seed(derive_seed(training_seed(config), "gate-batches", 1))
    losses = adam_fit(config, classifier, windows, labels,
                      lambda: torch.multinomial(weights, config.gate_batch, replacement=True, generator=batches),
                      nn.functional.cross_entropy)
    with torch.no_grad():
        chosen = torch.cat([classifier(windows[i : i + 4096]).argmax(-1) for i in range(0, len(windows), 4096)])
    own = people > 0.5
    figures = {"windows": int(len(windows)), "members": len(members), "final_loss": float(np.mean(losses[-50:])),
               "train_best_chosen": float((chosen == labels).float().mean()),
               # the share of the return at stake that the classifier's choice keeps, on its data (weighted)
               "train_gap_chosen": float((weights * (chosen == labels).float()).sum() / weights.sum()),
               "own_people_own_member_best": float((labels[own] == 0).float().mean()),
               "own_people_own_member_chosen": float((chosen[own] == 0).float().mean()),
               "labels": "return", "commit_step": int(config.gate_commit_step), "collect_seconds": round(collected - started, 1),
               "fit_seconds": round(time.perf_counter() - collected, 1)}
    save_classifier(config, classifier, figures, directory, started)
    return classifier


class ConventionGatedPolicy(MemberGate):
    """The member with the largest mean logit so far acts (the own member, ``members[0]``, at the first step);
    with ``commit_step`` k > 0, the own member for k steps, then the one picked on step k's window, to the end."""

    latent_name = "chosen draw"

    def __init__(self, members: Sequence[TrainedPolicy], classifier: FamiliarityClassifier, commit_step: int = 0) -> None:
        if len(members) < 2 or getattr(classifier, "net", None) is not None and classifier.net.outputs != len(members):
            raise ValueError(f"conv-gate: expected a classifier with one logit per member ({len(members)}, at least 2)")
        if isinstance(commit_step, bool) or not isinstance(commit_step, int) or commit_step < 0:
            raise ValueError(f"conv-gate: commit_step: expected an int >= 0, got {commit_step!r}")
        super().__init__(members, classifier.window)
        self.classifier, self.commit_step = classifier, commit_step

    def empty_logits(self, num_envs: int) -> torch.Tensor:
        return torch.zeros(num_envs, len(self.members))

    def chosen(self) -> np.ndarray:
        """[B]: the member acting in each scene (0, the own member, before any logit is counted)."""
        return (self.logit_sum / max(self.steps, 1)).argmax(-1).numpy() if self.steps else np.zeros(self.num_envs, dtype=np.int64)

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        window = self.push(observation)
        counts = self.pushed == self.commit_step if self.commit_step else self.pushed > 0  # the window holds the person's actions
        if counts:
            self.logit_sum += by_blocks(self.classifier, (window,), self.keys(observation.shape[0]))
            self.steps += 1
        self.pushed += 1
        actions = np.stack([member.act(observation) for member in self.members])  # [K, B, act]
        return actions[self.chosen(), np.arange(observation.shape[0])]

    def latent(self) -> np.ndarray | None:
        """[B, K]: the softmax of the mean logits so far (uniform before any; None before the first step)."""
        if not self.pushed:
            return None
        return torch.softmax(self.logit_sum / max(self.steps, 1), dim=-1).numpy()


def _member_dirs(run_dir: str) -> list[str]:
    folder = os.path.join(run_dir, MEMBERS)
    names = sorted((name for name in os.listdir(folder) if name.isdigit()), key=int) if os.path.isdir(folder) else []
    return [os.path.join(folder, name) for name in names]


@register_learner
class ConventionGateLearner(Learner):
    name = "conv-gate"
    config_class = ConventionGateConfig
    needs_partners = True

    def train(self, population: HumanPopulation, run_dir: str) -> ConventionGatedPolicy:
        populations = union_draws(self.name, population)
        if self.config.gate_threshold_from != "fixed" or self.config.start_from:
            raise ValueError(f"learner {self.name!r}: gate_threshold_from and start_from are the gate's and rma-gate's knobs; "
                             f"expected 'fixed' and '', got {self.config.gate_threshold_from!r} and {self.config.start_from!r}")
        if self.config.member_runs and "{draw}" not in self.config.member_runs:
            raise ValueError(f"conv-gate: member_runs {self.config.member_runs!r} has no {{draw}}; expected a template of run "
                             "directories, one per draw (e.g. 'RUN/runs/itch-d2@{draw}/rma-param-a100-s{draw}')")
        write_run_info(run_dir, self)
        for k, people in enumerate(populations):
            member_dir = os.path.join(run_dir, MEMBERS, str(k))
            if self.config.member_runs:
                spec, draw = draw_of(people)
                source = os.path.join(run_dir, self.config.member_runs.format(spec=spec, draw=draw))  # an absolute one stays
                self._copy_member(os.path.normpath(source), member_dir)
            else:  # a killed run resumes the member it was training; a finished one is loaded as it is
                RMAParam(self.config.rma_config()).train(people, member_dir)
        members = [load_policy(os.path.join(run_dir, MEMBERS, str(k))) for k in range(len(populations))]
        classifier = load_familiarity(os.path.join(run_dir, GATE))
        if classifier is None:  # a killed fit starts again: its data and steps are seeded
            classifier = fit_conventions(self.config, population, members, os.path.join(run_dir, GATE))
        return ConventionGatedPolicy(members, classifier, self.config.gate_commit_step)

    @staticmethod
    def _copy_member(source: str, member_dir: str) -> None:
        """A finished run copied whole, arriving in one rename (a half-copied member is never taken for one)."""
        if os.path.isdir(member_dir):
            return
        matching_run(source, who="conv-gate", role="member_runs", name=RMAParam.name, config=None, knobs=())
        copy_folder(source, member_dir)

    @classmethod
    def load(cls, run_dir: str) -> ConventionGatedPolicy:
        members = [load_policy(path) for path in _member_dirs(run_dir)]
        classifier = load_familiarity(os.path.join(run_dir, GATE))
        if classifier is None or len(members) < 2:
            raise ValueError(f"{run_dir}: the conv-gate's members or classifier have not been saved yet; train the run to the end")
        learner, _ = read_run_info(run_dir)
        return ConventionGatedPolicy(members, classifier, learner.config.gate_commit_step)
