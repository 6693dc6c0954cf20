"""Evaluation of robot policies with population humans, per split (DESIGN.md, Evaluation).

The normalized reward of a robot policy pi with a member human h is
(R(pi, h) - R(zero, h)) / (R(expert_h, h) - R(zero, h)), R the mean episode return, zero a robot that
does nothing, expert_h the co-optimized robot of h's run (so the oracle scores 1 by construction).
Members whose expert is not better than the idle robot by at least ``min_gap`` are left out of the
mean (their ratio is undefined) and counted.

Beside the reward, every evaluation reports the env's own task metric (``task_metric`` of the env
class: together at the goal, scratches, cleaned fraction), so that a number means something. A
robot is any :class:`~learners.api.RobotPolicy`, or a reference by name (``zero``, ``scripted``,
``expert``: :mod:`learners.references`).

:func:`evaluate_learner` is the one evaluation protocol, of ``reproduce`` and of ``eval`` alike: the
policy on every member of both splits, then, for a learner that adapts, the adaptation's settings
chosen on train humans and the policy adapted to each test human and evaluated with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from assistive_marl.core import reduce_episode
from learners.api import HumanPopulation, Learner, RobotPolicy
from learners.frozen import FrozenHumanVectorEnv
from learners.references import REFERENCES, reference_policy
from learners.rollout import Step, play_episode

__all__ = ["MemberEvaluation", "evaluate_learner", "member_evaluation", "member_returns", "normalized_rewards", "scores"]


@dataclass
class MemberEvaluation:
    """Per-member means of one evaluation, and (with ``trace``) every scene's human side."""

    returns: np.ndarray  #: [members] mean episode return
    metric: np.ndarray  #: [members] mean of the env's task metric
    metric_name: str
    human_actions: np.ndarray | None = None  #: [scenes, T, human_act] (scene = member-major, episode-minor)
    human_observations: np.ndarray | None = None  #: [scenes, T, human_obs], the observation each action answered
    tasks: np.ndarray | None = None  #: [scenes, task_dim] privileged task vectors


def member_evaluation(
    population: HumanPopulation, members: Sequence[Any], policy: RobotPolicy | str, episodes: int = 2, seed: int = 0,
    trace: bool = False,
) -> MemberEvaluation:
    """``episodes`` episodes of ``policy`` (a RobotPolicy or a reference name) with each member."""
    if isinstance(policy, str):
        policy = reference_policy(policy)
    scenes = [i for i in range(len(members)) for _ in range(episodes)]
    env = FrozenHumanVectorEnv(population, members=members, num_envs=len(scenes), seed=seed)
    name, key, how = env.vector.envs[0].task_metric or ("return", "", "sum")
    total = np.zeros(len(scenes))
    metric, actions, observations = [], [], []

    def record(step: Step) -> None:
        nonlocal total
        total += step.reward
        metric.append(np.asarray(step.next_info[key], dtype=float) if key else step.reward)
        if trace:
            actions.append(step.next_info["human_action"])
            observations.append(step.next_info["human_observation"])

    try:
        last = play_episode(env, policy, seed=seed, assign=scenes, on_step=record)
    finally:
        env.close()
    per_member = lambda values: values.reshape(len(members), episodes).mean(axis=1)  # noqa: E731
    result = MemberEvaluation(per_member(total), per_member(reduce_episode(np.stack(metric), how)), name)
    if trace:
        result.human_actions = np.stack(actions, axis=1)
        result.human_observations = np.stack(observations, axis=1)
        result.tasks = np.asarray(last["task"])
    return result


def member_returns(population: HumanPopulation, members: Sequence[Any], policy: RobotPolicy | str, episodes: int = 2,
                   seed: int = 0) -> np.ndarray:
    """Mean return per member of ``policy`` (a RobotPolicy or a reference name)."""
    return member_evaluation(population, members, policy, episodes, seed).returns


def normalized_rewards(
    learned: np.ndarray, zero: np.ndarray, expert: np.ndarray, min_gap: float = 1e-3
) -> tuple[float, int]:
    """Mean normalized reward over members with a defined ratio, and how many were left out."""
    gap = expert - zero
    keep = gap > min_gap
    if not keep.any():
        return float("nan"), int((~keep).sum())
    return float(np.mean((learned[keep] - zero[keep]) / gap[keep])), int((~keep).sum())


def scores(evaluation: MemberEvaluation) -> dict[str, Any]:
    """An evaluation as JSON: per-member returns and task metric."""
    return {"returns": evaluation.returns.tolist(), "metric": evaluation.metric.tolist(), "metric_name": evaluation.metric_name}


def evaluate_reference(population: HumanPopulation, name: str, episodes: int) -> dict[str, Any]:
    """A reference robot (``zero``, ``scripted``, ``expert``) on every member of both splits (seed 0)."""
    if name not in REFERENCES:
        raise ValueError(f"reference robot: expected one of {list(REFERENCES)}, got {name!r}")
    return {split: scores(member_evaluation(population, population.members(split), name, episodes)) for split in ("train", "test")}


def evaluate_learner(learner: Learner, policy: RobotPolicy, population: HumanPopulation, episodes: int, *,
                     adapt: bool = True, adapt_members: int | None = None) -> dict[str, Any]:
    """The evaluation protocol: ``policy`` on both splits (seeded by the learner's seed) and, for a
    learner that adapts (unless ``adapt`` is False), its settings chosen on train humans, then one
    adapted policy per test human (the first ``adapt_members``, or all) evaluated with that human."""
    seed = learner.config.seed
    out: dict[str, Any] = {split: scores(member_evaluation(population, population.members(split), policy, episodes, seed=seed))
                           for split in ("train", "test")}
    if adapt and learner.adapts:
        out["adaptation"] = learner.prepare_adaptation(policy, population)
        members = population.members("test")
        members = members[:adapt_members] if adapt_members else members
        adapted = [member_evaluation(population, [m], learner.adapt(policy, population, m), episodes, seed=seed) for m in members]
        out["adapted"] = {"returns": [float(a.returns[0]) for a in adapted], "metric": [float(a.metric[0]) for a in adapted],
                          "metric_name": adapted[0].metric_name}
    return out
