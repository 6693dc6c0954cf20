"""The gate's threshold set from training data (``gate_threshold_from="task-fold"``, docs/new-people-threshold.md's
candidate 17).

A gate's classifiers are fitted on the training tasks; at a held-out task they may take the robot's own
people for strangers. This module measures that on the training data alone, with stand-ins for the two
things a deployed gate meets that its fit never saw:

- **the fold**: the own draw's training tasks farthest from their mean (:func:`fold_tasks`), a stand-in
  for a held-out task range;
- **the held-out draw**: the union's last partner draw, a stand-in for a new person's draw.

Both classifiers are fitted again, as the job's own are, on the union without the fold's tasks and without
the held-out draw (``calibration/``); at each threshold of :data:`THRESHOLDS` the gate with them plays the
own draw's people at the fold's tasks and the held-out draw's people at the other training tasks; each
set's normalized mean return (its zero robot and experts) and their mean is the threshold's score, and the
best is picked (:func:`pick_threshold`). The deployed gate keeps its own classifiers at the picked threshold.
``gate_threshold.json`` holds the scores and the pick, written last: a killed calibration runs again,
seeded, and a finished one is read back.

The held-out draw is held out of the classifiers' second fit only: the members (the strangers' reader, fitted
with every draw's people, and with ``strangers_member="transferable"`` the teacher's pick) did see it, so its
score is the classifiers' stand-in for a new draw, not the members'. The own fold's zero-robot returns come from
the rollout over all the own train people (the tasks are read there), not from the fold's own scene starts.

``start_from_run`` gives a gate's run the finished parts of another run of the same learner that differs
only in what this module sets (the same networks at the same seed), so that only the calibration runs.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from typing import Any, Callable, Sequence

import numpy as np

from assistive_marl.files import PARTIAL_SUFFIX, STAGING_MARK, copy_entries, fsync_directory, write_json_atomic
from assistive_marl.randomness import derive_seed
from learners.api import HumanPopulation, Learner, RUN_INFO, RobotPolicy, matching_run
from learners.evaluation import member_evaluation, member_returns, normalized_mean_return
from learners.gate.familiarity import FamiliarityClassifier
from learners.mixed_draws import condition_key
from learners.trainer import training_seed

__all__ = ["CALIBRATION", "CALIBRATION_EPISODES", "THRESHOLD_FILE", "THRESHOLDS", "TrainMembersView", "calibrate_threshold",
           "fold_tasks", "pick_threshold", "read_threshold", "start_from_run"]

THRESHOLDS = (0.0, -0.5, -1.0, -1.5, -2.0)  #: the thresholds scored, from the default down (a tie goes to the first)
CALIBRATION = "calibration"  #: the run directory's folder of the fold's classifiers
THRESHOLD_FILE = "gate_threshold.json"  #: the thresholds' scores and the pick
CALIBRATION_EPISODES = 2  #: episodes per person at each threshold (the protocol's)
#: knobs a ``start_from`` source may differ in: they decide no network of the members nor of the job's classifiers
START_EXEMPT = frozenset({"gate_threshold", "gate_threshold_from", "gate_edge_share", "start_from"})
STARTED_FROM = "started_from.json"  #: written once a ``start_from`` copy is whole: the source it came from
#: the source's files a ``start_from`` copy leaves out: its config, its evaluation, and what this module writes
_NOT_COPIED = frozenset({RUN_INFO, "evaluation.json", THRESHOLD_FILE, CALIBRATION, STARTED_FROM})


def fold_tasks(tasks: np.ndarray, share: float) -> np.ndarray:
    """[N] bool over the distinct tasks ``tasks`` [N, T]: the ``round(share * N)`` farthest from their mean
    (Euclidean; at least 1 and at most N - 1; equal distances by order)."""
    tasks = np.asarray(tasks, dtype=np.float64)
    if tasks.ndim != 2 or len(tasks) < 2:
        raise ValueError(f"gate calibration: expected at least 2 distinct training tasks [N, T], got shape {tasks.shape}")
    count = min(max(1, int(round(share * len(tasks)))), len(tasks) - 1)
    distance = np.linalg.norm(tasks - tasks.mean(axis=0), axis=1)
    fold = np.zeros(len(tasks), dtype=bool)
    fold[np.argsort(-distance, kind="stable")[:count]] = True
    return fold


def pick_threshold(scores: Sequence[float], thresholds: Sequence[float] = THRESHOLDS) -> float:
    """The threshold of the best score (a tie: the first listed, the nearest the default)."""
    if len(scores) != len(thresholds) or not np.all(np.isfinite(scores)):
        raise ValueError(f"gate calibration: expected a finite score per threshold {list(thresholds)}, got {list(scores)}")
    return float(thresholds[int(np.argmax(scores))])


class TrainMembersView:
    """A population's members but those ``excluded`` refuses, with the population's humans and experts."""

    def __init__(self, population: Any, excluded: Callable[[Any], bool]) -> None:
        self.population, self.excluded = population, excluded
        self.env_id, self.spec = population.env_id, population.spec

    def members(self, split: str | None = None) -> list[Any]:
        return [m for m in self.population.members(split) if not self.excluded(m)]

    def human(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self.population.human(member)

    def expert(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        return self.population.expert(member)

    def is_partner(self, member: Any) -> bool:
        return self.population.is_partner(member)


def _threshold_record(run_dir: str) -> dict[str, Any] | None:
    path = os.path.join(run_dir, THRESHOLD_FILE)
    if not os.path.isfile(path):
        return None
    with open(path, encoding="utf-8") as handle:
        return json.load(handle)


def read_threshold(run_dir: str) -> float | None:
    """The picked threshold of ``run_dir``'s calibration, or None where it has not finished."""
    record = _threshold_record(run_dir)
    return None if record is None else float(record["pick"])


def _set_score(people: HumanPopulation, members: list[Any], policy: RobotPolicy, zero: np.ndarray, expert: np.ndarray,
               seed: int) -> float:
    return normalized_mean_return(member_returns(people, members, policy, CALIBRATION_EPISODES, seed), zero, expert)


def calibrate_threshold(config: Any, union: Any, fit: Callable[[Any, str, str], FamiliarityClassifier],
                        fitted: Callable[[str, Callable[[str, str], FamiliarityClassifier]], list[FamiliarityClassifier]],
                        gated: Callable[[list[FamiliarityClassifier], float], RobotPolicy], run_dir: str) -> float:
    """The threshold picked on the fold (module doc); ``fit(people, labels, folder)`` fits one classifier as the
    job's are, with ``people``; ``fitted(folder, fit)`` the classifiers a gate keeps in ``folder`` (fitting the
    missing ones); ``gated(classifiers, threshold)`` the gate with its members. Written to ``gate_threshold.json``."""
    record = _threshold_record(run_dir)
    if record is not None:
        share = record.get("gate_edge_share", config.gate_edge_share)  # unrecorded: 2026-12-24's first runs, at 0.25
        if share != config.gate_edge_share:
            raise ValueError(f"{run_dir}: its threshold was picked with gate_edge_share={share}, this config has "
                             f"{config.gate_edge_share}; expected the same (remove {THRESHOLD_FILE} and {CALIBRATION}/ to pick again)")
        return float(record["pick"])
    started = time.perf_counter()
    own, held_out = union.populations[0], union.populations[-1]
    seed = derive_seed(training_seed(config), "gate-calibration", 0)
    members = own.members("train")
    zero = member_evaluation(own, members, "zero", CALIBRATION_EPISODES, seed, trace=True)
    scene_tasks = np.asarray(zero.tasks, dtype=np.float64).reshape(len(members), CALIBRATION_EPISODES, -1)
    if not np.allclose(scene_tasks, scene_tasks[:, :1]):  # each member's scenes are consecutive and share its task
        raise RuntimeError("gate calibration: a member's scenes report different tasks; expected the rollout's scenes in member order")
    scene_tasks = scene_tasks[:, 0]
    tasks, task_of = np.unique(scene_tasks.round(6), axis=0, return_inverse=True)
    fold = fold_tasks(tasks, config.gate_edge_share)
    in_fold = fold[np.asarray(task_of).reshape(-1)]
    fold_keys = {condition_key(m.condition) for m, f in zip(members, in_fold) if f}
    held_out_ids = {m.id for m in held_out.members()}

    fit_people = TrainMembersView(union, lambda m: condition_key(m.condition) in fold_keys or m.id in held_out_ids)
    classifiers = fitted(os.path.join(run_dir, CALIBRATION), lambda labels, folder: fit(fit_people, labels, folder))
    sets = {"own_fold": (own, [m for m, f in zip(members, in_fold) if f], zero.returns[in_fold]),
            "held_out_draw": (held_out, [m for m in held_out.members("train") if condition_key(m.condition) not in fold_keys], None)}
    references = {}
    for name, (people, chosen, zero_returns) in sets.items():
        if not chosen:
            raise ValueError(f"gate calibration: the {name.replace('_', ' ')} set has no training members; expected the "
                             "same training conditions in every draw")
        if zero_returns is None:
            zero_returns = member_returns(people, chosen, "zero", CALIBRATION_EPISODES, seed)
        references[name] = (zero_returns, member_returns(people, chosen, "expert", CALIBRATION_EPISODES, seed))
    scores: dict[str, list[float]] = {name: [] for name in sets}
    for threshold in THRESHOLDS:
        for name, (people, chosen, _) in sets.items():
            scores[name].append(_set_score(people, chosen, gated(classifiers, threshold), *references[name], seed))
    mean = [float(np.mean(pair)) for pair in zip(*scores.values())]
    pick = pick_threshold(mean)
    write_json_atomic(os.path.join(run_dir, THRESHOLD_FILE), {
        "thresholds": list(THRESHOLDS), "gate_edge_share": config.gate_edge_share, "score": mean, **scores, "pick": pick,
        "fold_tasks": tasks[fold].tolist(), "fold_members": int(in_fold.sum()),
        "fold_member_ids": [m.id for m, f in zip(members, in_fold) if f], "training_tasks": len(tasks),
        "held_out_draw_name": str(held_out.spec.name), "held_out_members": len(sets["held_out_draw"][1]),
        "seconds": round(time.perf_counter() - started, 1)}, fsync=True)
    return pick


def start_from_run(learner: Learner, source: str, run_dir: str, finished: Callable[[str], Any]) -> None:
    """``run_dir`` given the finished parts of the run in ``source`` (``learner``'s name, the same knobs but
    :data:`START_EXEMPT`, and ``finished(source)`` not raising; refused otherwise): each top-level file and folder
    not yet in ``run_dir`` but its config, evaluation and calibration, each arriving in one rename (files being
    written there left out), then ``started_from.json``; once that is written, nothing is read from ``source``."""
    if os.path.isfile(os.path.join(run_dir, STARTED_FROM)):
        return
    knobs = {f.name for f in dataclasses.fields(learner.config)} - set(START_EXEMPT)
    matching_run(source, who=learner.name, role="start_from", name=learner.name, config=learner.config, knobs=knobs,
                 expected=f" that differs only in {sorted(START_EXEMPT)}")
    finished(source)
    copy_entries(source, run_dir, [name for name in sorted(os.listdir(source))
                                   if name not in _NOT_COPIED and not name.endswith(PARTIAL_SUFFIX) and STAGING_MARK not in name])
    fsync_directory(run_dir)
    write_json_atomic(os.path.join(run_dir, STARTED_FROM), {"source": os.path.abspath(source)}, fsync=True)
