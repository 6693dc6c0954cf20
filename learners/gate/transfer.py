"""The transferable policy of ``rma-gate`` with ``strangers_member="transferable"`` (docs/new-people-conventions.md's
candidate 16): of RMA's phase-1 policies, one per training draw, the one that does best with the other
training draws' people when told the task.

With a new person, a robot of their own draw does not exist, and one draw's policy carries that draw's
convention. Some draws' policies carry further than others (on bathing, draw 0's keeps 0.88 of a new
person's own experts' score on the true task where the pair's own draw's keeps 0.68), and which one can
be measured in training: the training draws' tasks are known there. So, in the run directory:

- ``teachers/k``: RMA's phase 1 (the ``rma-teacher`` learner: the policy on the true task) trained with
  draw k's people alone, at this config's seed; ``teachers/0`` is ``own/``'s phase 1, copied;
- ``transfer.json``: each teacher's normalized mean return with every other training draw's train people
  (``TRANSFER_EPISODES`` each, against that draw's zero robot and experts on the same episodes), and the
  pick: the teacher with the best mean over the draws not its own.

The strangers' member then starts from a copy of the pick's phase 1 and fits its adapter with every
training draw's people (``adapter_people="partners"``), as ``rma-gate``'s strangers' member does on the
own draw's policy.
"""

from __future__ import annotations

import json
import logging
import os
import time
from typing import Any, Sequence

import numpy as np

from assistive_marl.files import write_json_atomic
from assistive_marl.randomness import derive_seed
from learners.api import HumanPopulation
from learners.evaluation import member_evaluation, normalized_mean_return
from learners.references import EXPERT, ZERO
from learners.rma import RMAConfig, RMATeacher
from learners.trainer import copy_training, training_seed

logger = logging.getLogger(__name__)

__all__ = ["TEACHERS", "TRANSFER", "TRANSFER_EPISODES", "pick_first", "transfer_pick", "transferable_teacher"]

TEACHERS = "teachers"  #: the run directory's folder of the draws' phase-1 policies, one sub-folder per draw
TRANSFER = "transfer.json"  #: the teachers' scores with the other draws' people, and the pick
TRANSFER_EPISODES = 2  #: episodes per person of each teacher's (and reference's) evaluation with a draw's people


def transfer_pick(scores: np.ndarray) -> int:
    """The teacher with the best mean score over the other draws: ``scores`` [teachers, draws], NaN on a
    teacher's own draw (the first of a tie)."""
    scores = np.asarray(scores, dtype=np.float64)
    return int(np.nanargmax(np.nanmean(scores, axis=1)))


def transferable_teacher(config: RMAConfig, populations: Sequence[HumanPopulation], run_dir: str, own_dir: str) -> int:
    """Train (or resume) the draws' teachers, score them with the other draws' people, and return the pick
    (``transfer.json`` written last: a run killed before it scores the teachers again, seeded)."""
    path = os.path.join(run_dir, TRANSFER)
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as handle:
            return int(json.load(handle)["pick"])
    teachers = []
    for k, people in enumerate(populations):
        directory = os.path.join(run_dir, TEACHERS, str(k))
        if k == 0:  # the own draw's teacher is own/'s phase 1: the same config, seed and people
            copy_training(own_dir, directory)  # once: a copied or trained teacher is kept
        teachers.append(RMATeacher(config).train(people, directory))
    started = time.perf_counter()
    seed = derive_seed(training_seed(config), "transfer-scores", 0)
    scores = np.full((len(populations), len(populations)), np.nan)
    for j, people in enumerate(populations):
        members = people.members("train")
        zero, expert = (member_evaluation(people, members, name, TRANSFER_EPISODES, seed=seed).returns for name in (ZERO, EXPERT))
        for k, teacher in enumerate(teachers):
            if k != j:
                returns = member_evaluation(people, members, teacher, TRANSFER_EPISODES, seed=seed).returns
                scores[k, j] = normalized_mean_return(returns, zero, expert)
    pick = transfer_pick(scores)
    logger.info("rma-gate: the transferable teacher is draw %d's (mean %.3f with the other draws' people)", pick,
                float(np.nanmean(scores[pick])))
    write_json_atomic(path, {"scores": [[None if np.isnan(v) else float(v) for v in row] for row in scores], "pick": pick,
                             "draws": [getattr(p.spec, "name", str(i)) for i, p in enumerate(populations)],
                             "episodes": TRANSFER_EPISODES, "seconds": round(time.perf_counter() - started, 1)})
    return pick


def pick_first(populations: Sequence[Any], pick: int) -> list[Any]:
    """``populations`` with the pick's draw first (its phase 1 is the strangers' member's), the rest in order."""
    return [populations[pick], *(p for i, p in enumerate(populations) if i != pick)]
