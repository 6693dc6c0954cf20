"""The ``oracle`` learner: trains nothing; its policy is each member's co-optimized expert, which
observes the task (:class:`~learners.references.ExpertRobot`). Its normalized reward is 1 by
construction: the top of every table."""

from __future__ import annotations

from learners.api import HumanPopulation, Learner, register_learner, write_run_info
from learners.references import ExpertRobot

__all__ = ["OracleLearner"]


@register_learner
class OracleLearner(Learner):
    name = "oracle"

    def train(self, population: HumanPopulation, run_dir: str) -> ExpertRobot:
        write_run_info(run_dir, self)
        return ExpertRobot()

    @classmethod
    def load(cls, run_dir: str) -> ExpertRobot:
        return ExpertRobot()
