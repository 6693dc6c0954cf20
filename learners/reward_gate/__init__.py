"""The ``known-people-reward-gate`` learner (docs/new-people-reward.md's candidate 20): candidate 18's gate between a
policy for the own people and one for strangers, the strangers' one reading the task from the shared reward.

The own member is RMA's phase-1 policy trained with the own draw's people on the true task, acting on the posterior
mean task and C_H under the own draw's human networks (:class:`~learners.known_people.KnownPeoplePosterior`, which
reads its own people exactly from their first push); the strangers' member is candidate 19b's, the same phase 1
trained with every training draw's people, acting on the task and C_H read from the reward
(:class:`~learners.reward_reader.RewardPosteriorTeacher`). As in candidate 18 the own member acts while the best
(network, task) hypothesis predicts the person's actions to an RMS error of ``familiar_error`` (0.02 per entry),
else the strangers' member; no classifier, nothing fitted for the gate.

Both members are ``reward-posterior`` runs in ``own/`` and ``strangers/`` (the own draw's people; the union's), each
trained with this config's RMA and reader knobs, or copied whole from finished runs of the same knobs (``own_run``,
``strangers_run``: nothing trains). The own draw's networks are saved in ``known-people/`` (as candidate 18's).
It needs an env whose robot observes all the person observes but the task and all its task reward depends on (the
reacher), partner draws, and a deployment that reports the reward.
"""

from __future__ import annotations

import dataclasses
import os

from assistive_marl.files import copy_folder
from learners.api import HumanPopulation, Learner, load_policy, matching_run, other_run_path, read_run_info, register_learner, write_run_info
from learners.gate import OWN, STRANGERS
from learners.known_people import KnownPeopleGate, KnownPeopleReaderKnobs, env_class_of, known_people_gate, saved_people
from learners.mixed_draws import union_draws
from learners.reward_reader import RewardPosteriorConfig, RewardPosteriorLearner, reward_env_class

__all__ = ["RewardGateConfig", "RewardGateLearner"]


@dataclasses.dataclass
class RewardGateConfig(KnownPeopleReaderKnobs, RewardPosteriorConfig):
    """The members' knobs (``reward-posterior``'s), the known-people posterior's and the gate's, and the members' source."""

    #: a finished ``reward-posterior`` run of these knobs, trained with the own draw's people, copied as the own member
    #: (``{seed}``: this config's; relative to the run directory); empty: train it
    own_run: str = ""
    #: the same, trained with every training draw's people, copied as the strangers' member; empty: train it
    strangers_run: str = ""


@register_learner
class RewardGateLearner(Learner):
    """Candidate 18's gate; the own member on the own networks' reading, the strangers' on the reward's (candidate 19b)."""

    name = "known-people-reward-gate"
    config_class = RewardGateConfig
    needs_partners = True

    @classmethod
    def env_refusal(cls, env_id: str) -> str | None:
        try:
            env_class_of(env_id, cls.name)
            reward_env_class(env_id, cls.name)
        except ValueError as error:
            return str(error)
        return None

    def member_learner(self) -> RewardPosteriorLearner:
        """The ``reward-posterior`` learner of this config's member knobs."""
        names = {f.name for f in dataclasses.fields(RewardPosteriorConfig)}
        return RewardPosteriorLearner(RewardPosteriorConfig(**{k: getattr(self.config, k) for k in names}))

    def train(self, population: HumanPopulation, run_dir: str) -> KnownPeopleGate:
        draws = union_draws(self.name, population)
        refusal = self.env_refusal(draws[0].env_id)
        if refusal:
            raise ValueError(refusal)
        os.makedirs(run_dir, exist_ok=True)
        write_run_info(run_dir, self)
        member = self.member_learner()
        for part, people, knob_name in ((OWN, draws[0], "own_run"), (STRANGERS, population, "strangers_run")):
            destination = os.path.join(run_dir, part)
            if getattr(self.config, knob_name) and not os.path.exists(destination):
                self._copy_member(other_run_path(self, knob_name, run_dir), destination, member)
            elif not getattr(self.config, knob_name):  # trains, resumes, or finds it finished
                member.train(people, destination)
        return known_people_gate(run_dir, self.config, saved_people(run_dir, draws[0]))

    def _copy_member(self, source: str, destination: str, member: RewardPosteriorLearner) -> None:
        """``source`` copied whole as ``destination``, refused unless it is a finished run of ``member``'s knobs."""
        matching_run(source, who=self.name, role="member run", name=member.name, config=member.config,
                     knobs=[f.name for f in dataclasses.fields(RewardPosteriorConfig)],
                     expected=" with this config's member knobs")
        load_policy(source)  # refuses an unfinished run
        copy_folder(source, destination, skip_unfinished=True)

    @classmethod
    def load(cls, run_dir: str) -> KnownPeopleGate:
        learner, _ = read_run_info(run_dir)
        return known_people_gate(run_dir, learner.config)
