"""The reference robots every table shows beside the learners, as :class:`~learners.api.RobotPolicy` objects.

- ``zero``: a robot that does nothing (the floor of the normalized reward);
- ``scripted``: the env's goal-blind scripted robot (``goal_blind_robot``: it reads only what the
  robot observes, never the task): a learner that does not beat it has not read the human;
- ``expert``: each scene's member expert, the co-optimized robot of the member's run, which observes
  the task (the top of the normalized reward; the ``oracle`` learner returns it).

``expert`` and ``scripted`` read the scenes directly, so they need ``attach(env)`` (the rollout
calls it) before acting.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

__all__ = ["EXPERT", "ExpertRobot", "REFERENCES", "SCRIPTED", "ScriptedRobot", "ZERO", "ZeroRobot", "reference_policy"]

ZERO, SCRIPTED, EXPERT = "zero", "scripted", "expert"


class _Reference:
    """Shared no-op parts: references keep no history and have no latent."""

    reads_scenes = True  #: acts only inside a rollout, on the scenes it is attached to (the member's expert, the goal)

    def __init__(self) -> None:
        self.env: Any = None

    def attach(self, env: Any) -> None:
        self.env = env

    def reset(self, num_envs: int) -> None:
        pass

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        pass

    def latent(self) -> None:
        return None

    def _attached(self) -> Any:
        if self.env is None:
            raise ValueError(f"{type(self).__name__} reads the scenes: attach(env) it to a FrozenHumanVectorEnv first")
        return self.env


class ZeroRobot(_Reference):
    """Does nothing."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.zeros((observation.shape[0], self._attached().robot_action_dim))


class ExpertRobot(_Reference):
    """Each scene's member expert, on the task-observing observation only it gets."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        return self._attached().expert_actions()


class ScriptedRobot(_Reference):
    """The env's goal-blind scripted robot, scene by scene."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        return np.stack([scene.goal_blind_robot() for scene in self._attached().vector.envs])


REFERENCES: dict[str, Callable[[], _Reference]] = {ZERO: ZeroRobot, SCRIPTED: ScriptedRobot, EXPERT: ExpertRobot}


def reference_policy(name: str) -> _Reference:
    """A fresh reference robot by name (``zero``, ``scripted``, ``expert``)."""
    if name not in REFERENCES:
        raise ValueError(f"reference robot: expected one of {list(REFERENCES)}, got {name!r}")
    return REFERENCES[name]()
