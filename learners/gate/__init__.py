"""The ``gate`` learner (docs/new-people.md's candidate 6): a robot that tells the people it trained
with from strangers, and acts as a different GRU with each.

A robot trained with one co-optimization draw's humans learns that draw's conventions, which mislead
it with another draw's people; trained with many draws' humans it learns no convention and loses
skill with its own. The gate keeps both robots and chooses between them:

- ``own/``: a GRU (the ``rnn`` learner, this config's GRU knobs) trained with the own draw's people
  alone, the first population of the :class:`~learners.mixed_draws.PopulationUnion` it is given;
- ``strangers/``: the same GRU trained with the whole union (the own draw and the partner draws);
- ``gate/``: a familiarity classifier (:mod:`learners.gate.familiarity`), a GRU over the last
  ``gate_window`` steps of the robot's history, fitted to tell the own draw's train people (label 1)
  from the partner draws' (label 0) on episodes both GRUs play; or, with ``gate_labels="return"``, to
  tell the scenes where the own GRU scores at least as much as the strangers' GRU (both play every
  scene from the same start) from the rest, each scene weighted by the return its choice decides.

With ``gate_labels="both"`` both classifiers are fitted (by return in ``gate/``, by people in
``gate-people/``: the same data seeds, so the same networks as the single-label gates'), and the
strangers' GRU acts only where both call for it (docs/new-people-rma-readers.md's candidate 11).

Deployed (:class:`GatedPolicy`), the classifier's logit is averaged over the episode so far; at or
above ``gate_threshold`` the own GRU acts, else the strangers' GRU (with two classifiers: the own GRU
where either mean logit is at or above it). At an episode's first step, before
any of the person's actions is in the window, the logit is not counted (the classifier's data has no
such window) and the mean is taken as 0: no evidence either way, so the own GRU acts at the default
threshold. Both GRUs see every step, so each
has its window whichever acted. The policy's latent is sigmoid of the mean logit less the threshold (so
it crosses 0.5 where the members switch): at threshold 0 the probability that the person is one of its own
(or, labelled by return, that the own GRU scores more with them; with two classifiers, of the larger mean logit).

With the same seed and GRU knobs, ``own/`` and ``strangers/`` are the networks the ``rnn`` learner
trains on the own draw and on the union (the protocol's ``rnn`` and ``rnn-partners`` rows). It needs
partner draws: a population that is not a union is refused.

``rma-gate`` (docs/new-people.md's next step after candidate 7) is the same gate between two
``rma-param`` runs that share phase 1 (RMA's policy at the true task, trained with the own draw's
people; the same seed, so the same network: trained once, in ``own/``, and copied to ``strangers/``)
and differ in phase 2: ``own/`` reads the task with an adapter fitted with the own draw's people,
``strangers/`` with one fitted with every draw's (``adapter_people="partners"``). Its classifier's
labels default to ``"return"``. With ``strangers_member="gru"`` its strangers' member is instead the
GRU of ``strangers_window`` steps trained with every draw's people (the ``rnn`` learner on the union:
``gate-return-w32``'s strangers' member), and only ``own/`` runs RMA (docs/new-people-gate-windows.md's
candidate 14). With ``strangers_member="transferable"`` (docs/new-people-conventions.md's candidate 16)
the strangers' member's phase 1 is not the own draw's policy but the training draw's that does best with
the other draws' people on the true task (:mod:`learners.gate.transfer`), read by an adapter fitted with
every draw's people.

With ``gate_threshold_from="task-fold"`` (docs/new-people-threshold.md's candidate 17) the threshold is not a
knob but picked in the job from training data (:mod:`learners.gate.calibration`): on the own draw's training
tasks farthest from their mean and the union's last draw, both held out of a second fit of the classifiers.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Callable, Sequence

import numpy as np
import torch

from learners.api import HumanPopulation, Learner, load_policy, other_run_path, read_run_info, register_learner, write_run_info
from learners.gate.calibration import THRESHOLD_FILE, calibrate_threshold, read_threshold, start_from_run
from learners.gate.familiarity import FamiliarityClassifier, fit_familiarity, load_familiarity
from learners.gate.members import MemberGate
from learners.gate.transfer import TEACHERS, pick_first, transferable_teacher
from learners.mixed_draws import PopulationUnion, union_draws
from learners.policy import TrainedPolicy
from learners.rl.knobs import knob
from learners.rl.rows import by_blocks
from learners.rma import RMAConfig, RMAParam
from learners.rnn import RNNConfig, RNNLearner
from learners.trainer import TrainerConfig, copy_training

__all__ = ["CLASSIFIER_LABELS", "GateConfig", "GateKnobs", "GateLearner", "GatedPolicy", "RMAGateConfig", "RMAGateLearner", "RMAMemberKnobs",
           "classifier_dirs", "saved_classifiers"]

OWN, STRANGERS, GATE = "own", "strangers", "gate"  #: the run directory's sub-folders
#: the classifiers each ``gate_labels`` fits, by their labels; the first is saved in ``gate/``, a second in ``gate-<labels>/``
CLASSIFIER_LABELS = {"people": ("people",), "return": ("return",), "both": ("return", "people")}


def classifier_dirs(run_dir: str, gate_labels: str) -> list[tuple[str, str]]:
    """(labels, folder) of each classifier a gate with ``gate_labels`` keeps in ``run_dir``."""
    return [(labels, os.path.join(run_dir, GATE if i == 0 else f"{GATE}-{labels}"))
            for i, labels in enumerate(CLASSIFIER_LABELS[gate_labels])]


def saved_classifiers(run_dir: str, gate_labels: str,
                      fit: Callable[[str, str], FamiliarityClassifier] | None = None) -> list[FamiliarityClassifier]:
    """The classifiers a gate with ``gate_labels`` keeps in ``run_dir``; one not saved yet is ``fit(labels, folder)``,
    or without ``fit`` refused."""
    classifiers = []
    for labels, directory in classifier_dirs(run_dir, gate_labels):
        classifier = load_familiarity(directory)
        if classifier is None:
            if fit is None:
                raise ValueError(f"{run_dir}: the gate's familiarity classifier ({os.path.basename(directory)}/) has not been saved "
                                 "yet; train the run to the end")
            classifier = fit(labels, directory)
        classifiers.append(classifier)
    return classifiers


@dataclasses.dataclass
class GateKnobs:
    """The familiarity classifier's knobs."""

    gate_window: int = knob(16, low=1)  #: history steps the familiarity classifier reads
    gate_hidden: int = knob(64, low=1)  #: the classifier's GRU hidden size
    gate_own_scenes: int = knob(144, low=2)  #: its data: episodes with the own draw's train people (cycling them)
    gate_stranger_scenes: int = knob(288, low=2)  #: its data: episodes with partner draws' train people (drawn without replacement)
    gate_iterations: int = knob(600, low=1)  #: Adam steps of the classifier
    gate_batch: int = knob(512, low=2)  #: windows per step: half own, half strangers (labelled by return: drawn by the return gap)
    gate_lr: float = knob(1e-3, low=0, low_open=True)  #: the classifier's Adam learning rate
    #: the classifier's labels: whose person, which GRU scored more, or both (two classifiers; the strangers' GRU where both call for it)
    gate_labels: str = knob("people", choices=tuple(CLASSIFIER_LABELS))
    gate_threshold: float = knob(0.0)  #: mean logit over the episode so far at or above which the own GRU acts
    #: the threshold: ``gate_threshold`` ("fixed"), or picked in the job on a fold of training tasks and a held-out draw
    #: ("task-fold": :mod:`learners.gate.calibration`; ``gate_threshold`` is then not read)
    gate_threshold_from: str = knob("fixed", choices=("fixed", "task-fold"))
    gate_edge_share: float = knob(0.25, low=0, high=1, low_open=True, high_open=True)  #: with "task-fold": the own training tasks held out
    #: a finished run of this learner with these knobs but the threshold's (``{seed}``: this config's), relative to the
    #: run directory: its members and classifiers copied, not trained (the same networks); empty: train them
    start_from: str = ""


@dataclasses.dataclass
class GateConfig(GateKnobs, RNNConfig):
    """The GRU's knobs (both GRUs use them) and the familiarity classifier's."""

    def gru_config(self) -> RNNConfig:
        """This config's GRU knobs and trainer settings, as the ``rnn`` learner's config."""
        return RNNConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(RNNConfig)})


@dataclasses.dataclass
class RMAMemberKnobs(RMAConfig):
    """RMA's knobs (both members use them but ``adapter_people``, which each sets) and the strangers' member's."""

    #: the strangers' member: RMA's policy read by an adapter fitted with every draw's people ("rma"), or a GRU
    #: trained with every draw's people ("gru", its other knobs the ``rnn`` learner's defaults)
    #: or that adapter on the training draw's phase-1 policy that transfers best on the true task ("transferable")
    strangers_member: str = knob("rma", choices=("rma", "gru", "transferable"))
    strangers_window: int = knob(32, low=1)  #: with strangers_member="gru": the steps of history that GRU reads

    def rma_config(self, adapter_people: str) -> RMAConfig:
        """This config's RMA knobs and trainer settings, as the ``rma-param`` learner's config."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(RMAConfig)}
        return RMAConfig(**{**fields, "adapter_people": adapter_people})

    def gru_config(self) -> RNNConfig:
        """The strangers' GRU with ``strangers_member="gru"``: this config's trainer settings, ``strangers_window``."""
        trainer = {f.name: getattr(self, f.name) for f in dataclasses.fields(TrainerConfig)}
        return RNNConfig(**{**trainer, "window": self.strangers_window})


@dataclasses.dataclass
class RMAGateConfig(GateKnobs, RMAMemberKnobs):
    """RMA's knobs and the strangers' member's (:class:`RMAMemberKnobs`), and the classifier's."""

    gate_labels: str = knob("return", choices=tuple(CLASSIFIER_LABELS))  #: as GateKnobs', by return by default


class GatedPolicy(MemberGate):
    """The own member (the own GRU, or RMA's own reader) with the people the classifier calls familiar,
    the strangers' member with the rest (per scene, from the classifier's mean logit over the episode's
    steps after the first)."""

    #: what ``play`` calls its latent, by the classifier's labels: the probability that the person is one of its
    #: own, or that the own GRU scores more with them
    LATENT_NAMES = {"people": "familiar", "return": "own {member} better", "both": "own {member} chosen"}

    def __init__(self, own: TrainedPolicy, strangers: TrainedPolicy,
                 classifier: FamiliarityClassifier | Sequence[FamiliarityClassifier], threshold: float,
                 labels: str = "people", member: str = "GRU") -> None:
        """``classifier``: one, or several (the own GRU acts where any one's mean logit is at or above ``threshold``)."""
        self.classifiers = list(classifier) if isinstance(classifier, (list, tuple)) else [classifier]
        windows = {c.window for c in self.classifiers}
        if len(windows) != 1:
            raise ValueError(f"gate: expected classifiers reading the same window, got windows {sorted(windows)}")
        super().__init__([own, strangers], self.classifiers[0].window)
        self.threshold = float(threshold)
        self.classifier = self.classifiers[0]
        self.latent_name = self.LATENT_NAMES[labels].format(member=member)

    @property
    def own(self) -> TrainedPolicy:
        return self.members[0]

    @property
    def strangers(self) -> TrainedPolicy:
        return self.members[1]

    @strangers.setter
    def strangers(self, policy: TrainedPolicy) -> None:
        self.members[1] = policy

    def empty_logits(self, num_envs: int) -> torch.Tensor:
        return torch.zeros(len(self.classifiers), num_envs)

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        window = self.push(observation)
        if self.pushed:  # from the second step on, the window holds the person's actions
            keys = self.keys(observation.shape[0])
            self.logit_sum += torch.stack([by_blocks(classifier, (window,), keys) for classifier in self.classifiers])
            self.steps += 1
        self.pushed += 1
        familiar = (self._mean_logit() >= self.threshold).numpy()
        own, strangers = self.own.act(observation), self.strangers.act(observation)
        return np.where(familiar[:, None], own, strangers)

    def _mean_logit(self) -> torch.Tensor:
        """[B]: the mean logit so far (of the classifier calling most for the own GRU)."""
        return (self.logit_sum / max(self.steps, 1)).max(dim=0).values

    def latent(self) -> np.ndarray | None:
        """[B, 1]: sigmoid of the mean logit less the threshold, which crosses 0.5 where the members switch: at
        threshold 0 the probability that the person is one of the own draw's (0.5 before any evidence; None
        before the first step)."""
        if not self.pushed:
            return None
        return torch.sigmoid(self._mean_logit() - self.threshold).unsqueeze(-1).numpy()


@register_learner
class GateLearner(Learner):
    name = "gate"
    config_class = GateConfig
    needs_partners = True

    member_name: str = "GRU"  #: what ``play`` calls the own member

    def shares_training(self) -> bool:
        """Whether the members' shared trainer runs train the same network (then the strangers' member starts
        from a copy of the own member's: :func:`~learners.trainer.copy_training`)."""
        return False

    def start_strangers(self, people: HumanPopulation, run_dir: str) -> HumanPopulation:
        """Before the strangers' member trains (own/ has): where the members share training, its copy of own/'s;
        returns the people it trains with."""
        if self.shares_training():  # trained once, in own/
            copy_training(os.path.join(run_dir, OWN), os.path.join(run_dir, STRANGERS))
        return people

    def members(self, population: HumanPopulation) -> tuple[tuple[Learner, HumanPopulation], tuple[Learner, HumanPopulation]]:
        """(learner, people) of the own member and of the strangers' member: the GRU on the own draw and on the union."""
        gru = RNNLearner(self.config.gru_config())
        return (gru, population.populations[0]), (gru, population)

    def other_run(self, knob: str, run_dir: str) -> str:
        """The run a path knob of this config names (``{seed}``: this config's seed; relative to ``run_dir``)."""
        return other_run_path(self, knob, run_dir)

    def train_members(self, population: HumanPopulation, run_dir: str) -> None:
        """Train (or resume, or find finished) the own member and then the strangers' in ``run_dir``."""
        for (learner, people), part in zip(self.members(population), (OWN, STRANGERS)):
            if part == STRANGERS:
                people = self.start_strangers(people, run_dir)
            learner.train(people, os.path.join(run_dir, part))

    def train(self, population: HumanPopulation, run_dir: str) -> GatedPolicy:
        draws = union_draws(self.name, population)
        if self.config.gate_threshold_from == "task-fold" and len(draws) < 3:
            raise ValueError(f"learner {self.name!r}: gate_threshold_from='task-fold' holds one partner draw out of the "
                             f"classifiers' second fit; expected the own draw and at least 2 partner draws, got {len(draws)} draws")
        if self.config.start_from:
            start_from_run(self, self.other_run("start_from", run_dir), run_dir,
                           lambda folder: saved_classifiers(folder, self.config.gate_labels))
        write_run_info(run_dir, self)
        self.train_members(population, run_dir)
        own, strangers = (load_policy(os.path.join(run_dir, part)) for part in (OWN, STRANGERS))
        def fit(labels: str, directory: str) -> FamiliarityClassifier:  # a killed fit starts again: its data and steps are seeded
            return fit_familiarity(dataclasses.replace(self.config, gate_labels=labels), population, [own, strangers], directory)

        classifiers = saved_classifiers(run_dir, self.config.gate_labels, fit)
        threshold = self.config.gate_threshold
        if self.config.gate_threshold_from == "task-fold":
            def fit_with(people: HumanPopulation, labels: str, directory: str) -> FamiliarityClassifier:
                return fit_familiarity(dataclasses.replace(self.config, gate_labels=labels), people, [own, strangers], directory)

            threshold = calibrate_threshold(
                self.config, population, fit_with, lambda folder, fit: saved_classifiers(folder, self.config.gate_labels, fit),
                lambda fold, t: GatedPolicy(own, strangers, fold, t, self.config.gate_labels, self.member_name), run_dir)
        return GatedPolicy(own, strangers, classifiers, threshold, self.config.gate_labels, self.member_name)

    @classmethod
    def load(cls, run_dir: str) -> GatedPolicy:
        own, strangers = (load_policy(os.path.join(run_dir, part)) for part in (OWN, STRANGERS))
        learner, _ = read_run_info(run_dir)
        classifiers = saved_classifiers(run_dir, learner.config.gate_labels)
        threshold = learner.config.gate_threshold
        if learner.config.gate_threshold_from == "task-fold":
            threshold = read_threshold(run_dir)
            if threshold is None:
                raise ValueError(f"{run_dir}: the gate's threshold ({THRESHOLD_FILE}) has not been picked yet; train the run to the end")
        return GatedPolicy(own, strangers, classifiers, threshold, learner.config.gate_labels, cls.member_name)


@register_learner
class RMAGateLearner(GateLearner):
    """The gate between RMA's policy read by its own people's adapter and by every draw's people's."""

    name = "rma-gate"
    config_class = RMAGateConfig
    member_name = "adapter"
    def shares_training(self) -> bool:
        return self.config.strangers_member == "rma"  # phase 1: the same config, seed and (own draw's) people in both

    def members(self, population: HumanPopulation) -> tuple[tuple[Learner, HumanPopulation], tuple[Learner, HumanPopulation]]:
        """``rma-param`` on the own draw, and on the union with its adapter fitted with every draw's people (both
        phase 1s with the own draw's people); or, with ``strangers_member="gru"``, the ``rnn`` learner on the union."""
        own = (RMAParam(self.config.rma_config("own")), population.populations[0])
        if self.config.strangers_member == "gru":
            return own, (RNNLearner(self.config.gru_config()), population)
        return own, (RMAParam(self.config.rma_config("partners")), population)

    def start_strangers(self, people: HumanPopulation, run_dir: str) -> HumanPopulation:
        """With ``strangers_member="transferable"``: the pick's phase 1 copied, and the union with its draw first."""
        if self.config.strangers_member != "transferable":
            return super().start_strangers(people, run_dir)
        pick = transferable_teacher(self.config.rma_config("own"), people.populations, run_dir, os.path.join(run_dir, OWN))
        copy_training(os.path.join(run_dir, TEACHERS, str(pick)), os.path.join(run_dir, STRANGERS))
        return PopulationUnion(pick_first(people.populations, pick))
