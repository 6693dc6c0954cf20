"""The bookkeeping the gates share: trained members that all act at every step, a window of the robot's
history for a classifier, and the classifier's logits summed over the episode's counted steps. Which
member acts from those logits is each gate's own rule (:class:`~learners.gate.GatedPolicy`,
:class:`~learners.conv_gate.ConventionGatedPolicy`)."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from learners.gate.familiarity import history_window
from learners.history import HistoryWindow
from learners.policy import TrainedPolicy

__all__ = ["MemberGate"]


class MemberGate:
    """Members (``members[0]`` the own one) that act on every scene, with a history window of
    ``window_steps`` steps of the entries ``members[0]`` reads; subclasses set ``logit_sum``'s shape."""

    def __init__(self, members: Sequence[TrainedPolicy], window_steps: int) -> None:
        self.members, self.window_steps = list(members), window_steps
        self.num_envs = 0
        self.window: HistoryWindow | None = None
        self.logit_sum = torch.zeros(0)
        self.steps = self.pushed = 0  #: logits counted, steps acted since the reset

    def empty_logits(self, num_envs: int) -> torch.Tensor:
        """The zero logit sums of a reset for ``num_envs`` scenes."""
        raise NotImplementedError

    def attach(self, env) -> None:
        for member in self.members:
            member.attach(env)

    def reset(self, num_envs: int) -> None:
        self.num_envs = num_envs
        self.window = history_window(self.members[0], num_envs, self.window_steps)
        self.logit_sum, self.steps, self.pushed = self.empty_logits(num_envs), 0, 0
        for member in self.members:
            member.reset(num_envs)

    def push(self, observation: np.ndarray) -> torch.Tensor:
        """The window with this step's observation (a reset first where the scenes changed)."""
        if self.window is None or observation.shape[0] != self.num_envs:
            self.reset(observation.shape[0])
        return self.window.push(torch.as_tensor(observation, dtype=torch.float32))

    def keys(self, num_envs: int) -> torch.Tensor:
        """The scenes' keys, as the own member's (the classifier reads them to split its rows in blocks)."""
        return self.members[0].keys(num_envs)

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        self.window.record(torch.as_tensor(human_action, dtype=torch.float32), torch.as_tensor(robot_action, dtype=torch.float32))
        for member in self.members:
            member.observe(human_action, robot_action)
