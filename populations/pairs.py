"""Co-optimized pairs judged on the two-agent batched env: episode returns and task statistics.

Both agents are numpy policies here, callables from a batch of observations [B, obs] to actions
[B, act] (:class:`~populations.archive.FrozenPolicy`, a zero robot), and both observe the task: this
is the co-optimization's end-of-run evaluation of a human with its own robot and with an idle one
(``result.json``, the archive's run stats). It runs in the robot learners' frozen-human env and
rollout loop (:func:`learners.rollout.play_scenes`), the human as every scene's frozen human and the
robot as every scene's expert.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, Callable, Sequence

import numpy as np

from learners.frozen import FrozenHumanVectorEnv
from learners.references import ExpertRobot
from learners.rollout import Step, play_scenes

__all__ = ["EpisodeStats", "evaluate_pair", "zero_policy"]

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class EpisodeStats:
    """Per-episode figures of one evaluation, and their means."""

    returns: list[float] = field(default_factory=list)
    task_returns: list[float] = field(default_factory=list)
    human_action_norm: list[float] = field(default_factory=list)  #: mean |a_H| over the episode's steps
    final_infos: list[dict[str, float]] = field(default_factory=list)  #: infos at each episode's last step
    sums: list[dict[str, float]] = field(default_factory=list)  #: infos summed over each episode

    def summary(self) -> dict[str, float]:
        out = {
            "episodes": len(self.returns),
            "return": float(np.mean(self.returns)),
            "return_std": float(np.std(self.returns)),
            "task_return": float(np.mean(self.task_returns)),
            "human_action_norm": float(np.mean(self.human_action_norm)),
        }
        for key in self.final_infos[0] if self.final_infos else ():
            out[f"final_{key}"] = float(np.mean([i[key] for i in self.final_infos]))
        for key in self.sums[0] if self.sums else ():
            out[f"sum_{key}"] = float(np.mean([s[key] for s in self.sums]))
            out[f"any_{key}"] = float(np.mean([s[key] > 0 for s in self.sums]))  # share of episodes where it happened
        return out


def zero_policy(act_dim: int) -> Policy:
    """A robot (or human) that does nothing."""
    return lambda obs: np.zeros((obs.shape[0], act_dim))


@dataclass(frozen=True)
class _Scene:
    condition: dict[str, Any]


class _Pair:
    """One human and one robot as a :class:`~learners.api.HumanPopulation` of one member per condition,
    so that the pair runs in the robot learners' frozen-human env, the robot as every member's expert."""

    def __init__(self, env_id: str, human: Policy, robot: Policy, env_kwargs: dict[str, Any]) -> None:
        self.env_id, self._human, self._robot = env_id, human, robot
        self.spec = SimpleNamespace(env_kwargs=env_kwargs)

    def human(self, member: _Scene) -> Policy:
        return self._human

    def expert(self, member: _Scene) -> Policy:
        return self._robot


def evaluate_pair(
    env_id: str,
    human: Policy,
    robot: Policy,
    conditions: Sequence[dict[str, Any]],
    *,
    episodes_per_condition: int = 1,
    seed: int = 0,
    summed_keys: Sequence[str] = (),
    **env_kwargs: Any,
) -> EpisodeStats:
    """Run every condition ``episodes_per_condition`` times, all scenes in one batch (both agents observe
    the task: the robot acts as the scenes' expert)."""
    members = [_Scene(dict(c)) for c in conditions]
    scenes = np.array([i for i in range(len(members)) for _ in range(episodes_per_condition)], dtype=np.int64)
    returns, task_returns, action_norm = np.zeros(len(scenes)), np.zeros(len(scenes)), np.zeros(len(scenes))
    sums = {k: np.zeros(len(scenes)) for k in summed_keys}
    steps = 0

    def record(step: Step, part: slice) -> None:
        nonlocal steps
        steps = max(steps, step.t + 1)
        returns[part] += step.reward
        task_returns[part] += step.next_info["task_reward"]
        action_norm[part] += np.linalg.norm(np.clip(step.next_info["human_action"], -1, 1), axis=-1)
        for key in summed_keys:
            sums[key][part] += step.next_info[key]

    chunks = play_scenes(_Pair(env_id, human, robot, env_kwargs), members, ExpertRobot(), scenes, seed=seed, on_step=record)
    infos = {k: np.concatenate([np.asarray(c[k]) for c in chunks]) for k in chunks[0]}
    stats = EpisodeStats(returns.tolist(), task_returns.tolist(), (action_norm / steps).tolist())
    scalar_keys = [k for k, v in infos.items() if np.ndim(v) == 1 and k not in FrozenHumanVectorEnv.extra_infos]
    stats.final_infos = [{k: float(infos[k][i]) for k in scalar_keys} for i in range(len(scenes))]
    stats.sums = [{k: float(sums[k][i]) for k in summed_keys} for i in range(len(scenes))]
    return stats
