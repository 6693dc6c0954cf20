"""The history window the recurrent learners read (PALM's encoder, the RNN): the last ``window`` steps of (o_k, a^H_k, a^R_k).

At step t the window is [e_{t-w+1}, ..., e_{t-1}, (o_t, 0, 0)]: past entries carry the actions both
agents took at those steps; the current entry has zeros for the actions, which are not known yet
(the paper's section D). Before an episode's first steps the window is padded with zeros, and a reset
clears it, so nothing crosses from one episode (or one human) to the next.
"""

from __future__ import annotations

import torch

__all__ = ["HistoryWindow"]


class HistoryWindow:
    """A [B, window, obs + act_H + act_R] rolling buffer, one row of history per scene."""

    def __init__(self, num_envs: int, window: int, obs_dim: int, human_act_dim: int, robot_act_dim: int) -> None:
        if window < 1:
            raise ValueError(f"window: expected >= 1, got {window}")
        self.obs_dim, self.human_act_dim, self.robot_act_dim = obs_dim, human_act_dim, robot_act_dim
        self.buffer = torch.zeros(num_envs, window, obs_dim + human_act_dim + robot_act_dim)

    @property
    def entry_dim(self) -> int:
        return self.buffer.shape[-1]

    def reset(self) -> None:
        """Clear every scene."""
        self.buffer.zero_()

    def push(self, observation: torch.Tensor) -> torch.Tensor:
        """Start step t with o_t [B, obs]; returns the window [B, window, entry] (a copy)."""
        if observation.shape != (self.buffer.shape[0], self.obs_dim):
            raise ValueError(f"observation: expected shape {(self.buffer.shape[0], self.obs_dim)}, got {tuple(observation.shape)}")
        self.buffer = torch.roll(self.buffer, shifts=-1, dims=1)
        self.buffer[:, -1] = 0.0
        self.buffer[:, -1, : self.obs_dim] = observation
        return self.buffer.clone()

    def record(self, human_action: torch.Tensor, robot_action: torch.Tensor) -> None:
        """Fill in the actions of step t once both agents have acted."""
        self.buffer[:, -1, self.obs_dim : self.obs_dim + self.human_act_dim] = human_action
        self.buffer[:, -1, self.obs_dim + self.human_act_dim :] = robot_action
