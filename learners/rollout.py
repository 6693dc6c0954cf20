"""The one rollout loop of the robot learners: a robot policy with frozen humans, one episode of B scenes.

Training, evaluation, adaptation data and the references all run :func:`play_episode`: reset the
scenes (seeded, members assigned or drawn), reset the policy (``start_episode(new_member)`` for a
policy that has it, so a memory across episodes stays while the human does; else ``reset``), then
for each step ``act`` -> ``env.step`` -> ``observe`` (and ``observe_reward``, where the policy has
it) and hand the step to ``on_step``. :func:`play_interactions` plays a policy's ``interactions``
consecutive episodes with the same members (1 for every policy without memory across episodes). Episodes of a
:class:`~learners.frozen.FrozenHumanVectorEnv` all end together, by truncation at the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from learners.api import RobotPolicy
from learners.frozen import FrozenHumanVectorEnv

__all__ = ["MAX_SCENES", "Step", "interactions_of", "play_episode", "play_interactions", "scene_chunks"]

#: scenes one evaluation rollout steps at once (30-37 MB of PyBullet heap each, given back when the chunk's
#: env closes: ``assistive_marl.physics.release_freed_memory``); more are played in chunks
MAX_SCENES = 200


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
    next_observation: np.ndarray | None = None  #: [B, obs] the robot's observation after the step
    interaction: int = 0  #: which consecutive episode with the same members (:func:`play_interactions`)


def play_episode(
    env: FrozenHumanVectorEnv,
    policy: RobotPolicy,
    *,
    seed: int | None = None,
    assign: Sequence[int] | None = None,
    on_step: Callable[[Step], None] | None = None,
    interaction: int = 0,
) -> dict[str, Any]:
    """One episode of every scene; returns the last step's infos."""
    obs, info = env.reset(seed=seed, assign=assign)
    attach = getattr(policy, "attach", None)
    if attach is not None:
        attach(env)
    start_episode = getattr(policy, "start_episode", None)
    if start_episode is not None:
        start_episode(info["new_member"])
    else:
        policy.reset(env.num_envs)
    observe_reward = getattr(policy, "observe_reward", None)
    for t in range(env.max_steps):
        action = policy.act(obs)
        next_obs, rewards, _, truncations, next_info = env.step(action)
        policy.observe(next_info["human_action"], action)
        if observe_reward is not None:
            observe_reward(rewards)
        if on_step is not None:
            on_step(Step(t, obs, info, action, rewards, truncations, next_info, next_obs, interaction))
        obs, info = next_obs, next_info
    return info


def interactions_of(policy: RobotPolicy) -> int:
    """Consecutive episodes with one human a policy is meant to be run for (its ``interactions``, or 1)."""
    return int(getattr(policy, "interactions", 1))


def play_interactions(
    env: FrozenHumanVectorEnv,
    policy: RobotPolicy,
    *,
    seed: int | None = None,
    assign: Sequence[int] | None = None,
    on_step: Callable[[Step], None] | None = None,
) -> dict[str, Any]:
    """``interactions_of(policy)`` consecutive episodes of every scene with the same members (the
    k-th seeded ``seed + k``), the policy's memory carried between them; returns the last infos."""
    info: dict[str, Any] = {}
    for k in range(interactions_of(policy)):
        info = play_episode(env, policy, seed=None if seed is None else seed + k, assign=assign, on_step=on_step, interaction=k)
    return info


def scene_chunks(count: int, max_scenes: int = MAX_SCENES) -> list[tuple[int, slice]]:
    """(chunk index, slice) over ``count`` scenes in chunks of at most ``max_scenes``, so that an
    evaluation of a large split (itch D3: 432 scenes) stays within memory; chunk c of a rollout
    seeded s is seeded s + 1,000,003 c (chunk 0 keeps s: a split that fits in one is unchanged)."""
    if max_scenes < 1:
        raise ValueError(f"max_scenes: expected >= 1, got {max_scenes}")
    return [(c, slice(start, min(start + max_scenes, count))) for c, start in enumerate(range(0, count, max_scenes))]
