"""Co-optimized pairs judged on the two-agent batched env: episode returns and task statistics.

Both agents are numpy policies here, callables from a batch of observations [B, obs] to actions
[B, act] (:class:`~populations.archive.FrozenPolicy`, a zero robot), and both observe the task: this
is the co-optimization's end-of-run evaluation of a human with its own robot and with an idle one
(``result.json``, the archive's run stats). A robot learner, which sees only the robot's side with
frozen humans, runs :func:`learners.rollout.play_episode` instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from assistive_marl.core import HUMAN, ROBOT
from assistive_marl.vector import VectorEnv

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
    """Run every condition ``episodes_per_condition`` times, all scenes in one batch."""
    scenes = [c for c in conditions for _ in range(episodes_per_condition)]
    vector = VectorEnv(env_id, len(scenes), autoreset=False, **env_kwargs)
    stats = EpisodeStats()
    try:
        obs, _ = vector.reset(seed=seed, options={"conditions": scenes})
        returns = np.zeros(len(scenes))
        task_returns = np.zeros(len(scenes))
        action_norm = np.zeros(len(scenes))
        sums = {k: np.zeros(len(scenes)) for k in summed_keys}
        for _ in range(vector.max_steps):
            human_action = np.asarray(human(obs[HUMAN]), dtype=np.float64)
            robot_action = np.asarray(robot(obs[ROBOT]), dtype=np.float64)
            obs, rewards, _, truncations, infos = vector.step({HUMAN: human_action, ROBOT: robot_action})
            returns += rewards
            task_returns += infos["task_reward"]
            action_norm += np.linalg.norm(np.clip(human_action, -1, 1), axis=-1)
            for key in summed_keys:
                sums[key] += infos[key]
        assert truncations.all()
        stats.returns = returns.tolist()
        stats.task_returns = task_returns.tolist()
        stats.human_action_norm = (action_norm / vector.max_steps).tolist()
        scalar_keys = [k for k, v in infos.items() if np.ndim(v) == 1]
        stats.final_infos = [{k: float(infos[k][i]) for k in scalar_keys} for i in range(len(scenes))]
        stats.sums = [{k: float(sums[k][i]) for k in summed_keys} for i in range(len(scenes))]
    finally:
        vector.close()
    return stats
