"""Normalized reward of robot policies with population humans, per split (DESIGN.md, Evaluation).

For a robot policy pi and a member human h: (R(pi, h) - R(zero, h)) / (R(expert_h, h) - R(zero, h)),
R the mean episode return, zero a robot that does nothing, expert_h the co-optimized robot of h's
run (so the oracle scores 1 by construction). Members whose expert is not better than the idle
robot by at least ``min_gap`` are left out of the mean (their ratio is undefined) and counted.

Beside the reward, every evaluation reports the env's own task metric (``task_metric`` of the env
class: together at the goal, scratches, cleaned fraction), so that a number means something.
A robot is a :class:`~learners.base.RobotPolicy`, or one of the references: ``"zero"`` (does
nothing), ``"expert"`` (each member's co-optimized robot, which sees the task) and ``"scripted"``
(the env's goal-blind scripted robot, ``goal_blind_robot``: it reads only what the robot observes).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from learners.frozen import FrozenHumanVectorEnv

__all__ = ["MemberEvaluation", "member_evaluation", "member_returns", "normalized_rewards", "ZERO", "EXPERT", "SCRIPTED",
           "REFERENCES"]

ZERO = "zero"
EXPERT = "expert"
SCRIPTED = "scripted"
REFERENCES = (ZERO, SCRIPTED, EXPERT)


@dataclass
class MemberEvaluation:
    """Per-member means of one evaluation, and (with ``trace``) every scene's human side."""

    returns: np.ndarray  #: [members] mean episode return
    metric: np.ndarray  #: [members] mean of the env's task metric
    metric_name: str
    human_actions: np.ndarray | None = None  #: [scenes, T, human_act] (scene = member-major, episode-minor)
    human_observations: np.ndarray | None = None  #: [scenes, T, human_obs], the observation each action answered
    tasks: np.ndarray | None = None  #: [scenes, task_dim] privileged task vectors


def _reduce(values: np.ndarray, how: str) -> np.ndarray:
    """[T, scenes] -> [scenes] as the env's ``task_metric`` says."""
    if how == "final":
        return values[-1]
    if how == "any":
        return (values != 0).any(axis=0).astype(float)
    if how == "sum":
        return values.sum(axis=0)
    raise ValueError(f"task_metric reduction: expected 'final', 'any' or 'sum', got {how!r}")


def member_evaluation(
    population: Any, members: Sequence[Any], policy: Any, episodes: int = 2, seed: int = 0, trace: bool = False,
) -> MemberEvaluation:
    """``episodes`` episodes of ``policy`` (a RobotPolicy or a reference name) with each member."""
    if isinstance(policy, str) and policy not in REFERENCES:
        raise ValueError(f"policy: expected a RobotPolicy or one of {list(REFERENCES)}, got {policy!r}")
    scenes = [i for i in range(len(members)) for _ in range(episodes)]
    env = FrozenHumanVectorEnv(population, members=members, num_envs=len(scenes), seed=seed)
    name, key, how = env.vector.envs[0].task_metric or ("return", "", "sum")
    try:
        obs, info = env.reset(seed=seed, assign=scenes)
        if not isinstance(policy, str):
            policy.reset(len(scenes))
        total = np.zeros(len(scenes))
        metric, actions, observations = [], [], []
        for _ in range(env.max_steps):
            if policy == ZERO:
                action = np.zeros((len(scenes), env.robot_action_dim))
            elif policy == EXPERT:
                action = info["expert_action"]
            elif policy == SCRIPTED:
                action = np.stack([e.goal_blind_robot() for e in env.vector.envs])
            else:
                action = policy.act(obs)
            if trace:
                observations.append(env.human_observation())
            obs, rewards, _, _, info = env.step(action)
            if not isinstance(policy, str):
                policy.record(info["human_action"], action)
            total += rewards
            metric.append(np.asarray(info[key], dtype=float) if key else rewards)
            if trace:
                actions.append(info["human_action"])
        tasks = np.asarray(info["task"]) if trace else None
    finally:
        env.close()
    per_member = lambda values: values.reshape(len(members), episodes).mean(axis=1)  # noqa: E731
    result = MemberEvaluation(per_member(total), per_member(_reduce(np.stack(metric), how)), name)
    if trace:
        result.human_actions = np.stack(actions, axis=1)
        result.human_observations = np.stack(observations, axis=1)
        result.tasks = tasks
    return result


def member_returns(population: Any, members: Sequence[Any], policy: Any, episodes: int = 2, seed: int = 0) -> np.ndarray:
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
