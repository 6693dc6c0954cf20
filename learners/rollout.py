"""The one rollout loop of the robot learners: a robot policy with frozen humans, one episode of B scenes.

Training, evaluation, adaptation data and the references all run :func:`play_episode`: reset the
scenes (seeded, members assigned or drawn), reset the policy (``start_episode(new_member)`` for a
policy that has it, so a memory across episodes stays while the human does; else ``reset``), then
for each step ``act`` -> ``env.step`` -> ``observe`` (and ``observe_reward``, where the policy has
it) and hand the step to ``on_step``. :func:`play_interactions` plays a policy's ``interactions``
consecutive episodes with the same members (1 for every policy without memory across episodes). Episodes of a
:class:`~learners.frozen.FrozenHumanVectorEnv` all end together, by truncation at the horizon.

Memory is bounded by one setting, the scene budget (:func:`scene_budget`: the most PyBullet scenes
a job keeps alive at once, 30-37 MB each): a rollout of more scenes plays as chunks of them in turn
(:class:`ScenePool`), training rollouts, evaluations, adaptation, latent figures and build reports
alike. Randomness is keyed by scene (:mod:`assistive_marl.randomness`), and policies compute in row
blocks keyed by scene (:mod:`learners.rl.rows`), so the chunking changes no number.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from assistive_marl.randomness import derive_seed
from assistive_marl.vector import DEFAULT_SCENE_BUDGET, SCENE_BUDGET_VARIABLE
from learners.api import RobotPolicy
from learners.frozen import FrozenHumanVectorEnv

__all__ = ["DEFAULT_SCENE_BUDGET", "SCENE_BUDGET_VARIABLE", "ScenePool", "Step", "interactions_of", "play_episode",
           "play_interactions", "play_scenes", "scene_budget"]


def scene_budget() -> int:
    """The most scenes a job keeps alive at once: ``$ASSISTIVE_MARL_MAX_SCENES``, else 32."""
    raw = os.environ.get(SCENE_BUDGET_VARIABLE)
    if raw is None or raw == "":
        return DEFAULT_SCENE_BUDGET
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"{SCENE_BUDGET_VARIABLE}: expected a positive int (scenes alive at once), got {raw!r}")
    return value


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
    k-th seeded ``derive_seed(seed, "evaluation", k)``), the policy's memory carried between them;
    returns the last infos."""
    info: dict[str, Any] = {}
    for k in range(interactions_of(policy)):
        info = play_episode(env, policy, seed=None if seed is None else derive_seed(seed, "evaluation", k), assign=assign,
                            on_step=on_step, interaction=k)
    return info


class ScenePool:
    """A rollout of ``total`` scenes with at most ``budget`` (default :func:`scene_budget`) alive at once.

    :meth:`chunks` hands out a :class:`~learners.frozen.FrozenHumanVectorEnv` for each chunk of
    consecutive scene keys in turn, the same PyBullet scenes every time (a smaller last chunk plays
    the first of them); keyword arguments go to the env (``seed``, ``members``, ``expert_labels``, ...).
    """

    def __init__(self, population: Any, split: str = "train", total: int = 1, *, budget: int | None = None,
                 **env_kwargs: Any) -> None:
        if isinstance(total, bool) or not isinstance(total, int) or total < 1:
            raise ValueError(f"total: expected a positive int (scenes in the rollout), got {total!r}")
        self.total = total
        self.budget = scene_budget() if budget is None else budget
        if isinstance(self.budget, bool) or not isinstance(self.budget, int) or self.budget < 1:
            raise ValueError(f"budget: expected a positive int (scenes alive at once), got {self.budget!r}")
        self._split, self._population, self._kwargs = split, population, env_kwargs
        self.env = FrozenHumanVectorEnv(population, split, min(total, self.budget), **env_kwargs)
        self._views: dict[int, FrozenHumanVectorEnv] = {}

    def chunks(self) -> Iterator[tuple[FrozenHumanVectorEnv, slice]]:
        """(env, the chunk's slice of the rollout's scenes), chunk after chunk; the env's keys are set."""
        size = self.env.num_envs
        for start in range(0, self.total, size):
            stop = min(start + size, self.total)
            env = self.env if stop - start == size else self._view(stop - start)
            env.set_keys(np.arange(start, stop))
            yield env, slice(start, stop)

    def _view(self, num_envs: int) -> FrozenHumanVectorEnv:
        if num_envs not in self._views:
            self._views[num_envs] = FrozenHumanVectorEnv(self._population, self._split, num_envs,
                                                         vector=self.env.vector.view(num_envs), **self._kwargs)
        return self._views[num_envs]

    def close(self) -> None:
        self.env.close()

    def __enter__(self) -> "ScenePool":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def play_scenes(population: Any, members: Sequence[Any], policy: RobotPolicy, assign: Sequence[int], *, seed: int,
                on_step: Callable[[Step, slice], None] | None = None, budget: int | None = None,
                expert_labels: bool = False) -> list[dict[str, Any]]:
    """Scene j plays ``interactions_of(policy)`` episodes with ``members[assign[j]]``, in chunks under
    the scene budget, every scene keyed by j; ``on_step(step, chunk slice)``. Returns each chunk's last infos."""
    last: list[dict[str, Any]] = []
    with ScenePool(population, total=len(assign), budget=budget, members=members, seed=seed,
                   expert_labels=expert_labels) as pool:
        for env, part in pool.chunks():
            record = None if on_step is None else (lambda step, part=part: on_step(step, part))
            last.append(play_interactions(env, policy, seed=seed, assign=list(assign[part]), on_step=record))
    return last
