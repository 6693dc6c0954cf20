"""Normalized reward of robot policies with population humans, per split (DESIGN.md, Evaluation).

For a robot policy pi and a member human h: (R(pi, h) - R(zero, h)) / (R(expert_h, h) - R(zero, h)),
R the mean episode return, zero a robot that does nothing, expert_h the co-optimized robot of h's
run (so the oracle scores 1 by construction). Members whose expert is not better than the idle
robot by at least ``min_gap`` are left out of the mean (their ratio is undefined) and counted.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from learners.frozen import FrozenHumanVectorEnv

__all__ = ["member_returns", "normalized_rewards", "ZERO", "EXPERT"]

ZERO = "zero"
EXPERT = "expert"


def member_returns(
    population: Any, members: Sequence[Any], policy: Any, episodes: int = 2, seed: int = 0,
    on_episode_end: Callable[[Any], None] | None = None,
) -> np.ndarray:
    """Mean return per member of ``policy`` (a RobotPolicy, ``"zero"`` or ``"expert"``)."""
    scenes = [i for i in range(len(members)) for _ in range(episodes)]
    env = FrozenHumanVectorEnv(population, members=members, num_envs=len(scenes), seed=seed)
    try:
        obs, info = env.reset(seed=seed, assign=scenes)
        if not isinstance(policy, str):
            policy.reset(len(scenes))
        total = np.zeros(len(scenes))
        for _ in range(env.max_steps):
            if policy == ZERO:
                action = np.zeros((len(scenes), env.robot_action_dim))
            elif policy == EXPERT:
                action = info["expert_action"]
            else:
                action = policy.act(obs)
            obs, rewards, _, _, info = env.step(action)
            if not isinstance(policy, str):
                policy.record(info["human_action"], action)
            total += rewards
    finally:
        env.close()
    return total.reshape(len(members), episodes).mean(axis=1)


def normalized_rewards(
    learned: np.ndarray, zero: np.ndarray, expert: np.ndarray, min_gap: float = 1e-3
) -> tuple[float, int]:
    """Mean normalized reward over members with a defined ratio, and how many were left out."""
    gap = expert - zero
    keep = gap > min_gap
    if not keep.any():
        return float("nan"), int((~keep).sum())
    return float(np.mean((learned[keep] - zero[keep]) / gap[keep])), int((~keep).sum())
