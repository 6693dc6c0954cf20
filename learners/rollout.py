"""The one rollout loop of the robot learners: a robot policy with frozen humans, one episode of B scenes.

Training, evaluation, adaptation data and the references all run :func:`play_episode`: reset the
scenes (seeded, members assigned or drawn), reset the policy, then for each step ``act`` ->
``env.step`` -> ``observe`` and hand the step to ``on_step``. Episodes of a
:class:`~learners.frozen.FrozenHumanVectorEnv` all end together, by truncation at the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from learners.api import RobotPolicy
from learners.frozen import FrozenHumanVectorEnv

__all__ = ["Step", "play_episode"]


@dataclass
class Step:
    """One step of B scenes, as the robot saw it."""

    t: int  #: step index within the episode
    observation: np.ndarray  #: [B, obs] what the robot acted on
    info: dict[str, Any]  #: the infos that came with ``observation`` (expert action, member, task)
    action: np.ndarray  #: [B, act_R]
    reward: np.ndarray  #: [B]
    truncated: np.ndarray  #: [B]
    next_info: dict[str, Any]  #: the step's infos (``human_action``, ``human_observation``, the env's infos)


def play_episode(
    env: FrozenHumanVectorEnv,
    policy: RobotPolicy,
    *,
    seed: int | None = None,
    assign: Sequence[int] | None = None,
    on_step: Callable[[Step], None] | None = None,
) -> dict[str, Any]:
    """One episode of every scene; returns the last step's infos."""
    obs, info = env.reset(seed=seed, assign=assign)
    attach = getattr(policy, "attach", None)
    if attach is not None:
        attach(env)
    policy.reset(env.num_envs)
    for t in range(env.max_steps):
        action = policy.act(obs)
        next_obs, rewards, _, truncations, next_info = env.step(action)
        policy.observe(next_info["human_action"], action)
        if on_step is not None:
            on_step(Step(t, obs, info, action, rewards, truncations, next_info))
        obs, info = next_obs, next_info
    return info
