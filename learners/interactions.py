"""Memory across episodes, for learners that read their past interactions with a human (LILI, RILI).

An interaction is one episode with one human. :class:`InteractionMemory` keeps, per scene, the last
``interactions`` finished interactions, each summarised as ``steps`` evenly spaced steps of
(o_k, a^H_k, a^R_k, r_k) and a presence flag: a [B, interactions, steps, entry + 1] tensor, the oldest
first, zeros (flag 0) where there was no such interaction. During an episode it records the
episode's steps; :meth:`start_episode` files the episode just played into the memory and then
clears the scenes whose human changed (``infos["new_member"]`` of
:class:`~learners.frozen.FrozenHumanVectorEnv`), so nothing crosses from one human to the next.
"""

from __future__ import annotations

import numpy as np
import torch

from learners.rl.mlp import MLPConfig, build_mlp

__all__ = ["InteractionMemory", "StrategyEncoder", "memory_entry_dim"]


def memory_entry_dim(obs_dim: int, human_act_dim: int, robot_act_dim: int) -> int:
    """Size of one remembered step: (o, a_H, a_R, r) and the presence flag."""
    return obs_dim + human_act_dim + robot_act_dim + 2


class InteractionMemory:
    """Per scene, the last ``interactions`` episodes with the current human, ``steps`` steps each."""

    def __init__(self, num_envs: int, interactions: int, steps: int, obs_dim: int, human_act_dim: int, robot_act_dim: int) -> None:
        if interactions < 1 or steps < 1:
            raise ValueError(f"interaction memory: expected interactions >= 1 and steps >= 1, got {interactions}, {steps}")
        self.num_envs, self.steps = num_envs, steps
        self.obs_dim, self.human_act_dim, self.robot_act_dim = obs_dim, human_act_dim, robot_act_dim
        self.entry_dim = obs_dim + human_act_dim + robot_act_dim + 1  # (o, a_H, a_R, r)
        self.memory = torch.zeros(num_envs, interactions, steps, memory_entry_dim(obs_dim, human_act_dim, robot_act_dim))
        self._episode: list[torch.Tensor] = []  # [B, entry] per step of the episode being played

    def tensor(self) -> torch.Tensor:
        """The memory [B, interactions, steps, entry + 1] (a copy)."""
        return self.memory.clone()

    def start_episode(self, new_human: np.ndarray | torch.Tensor) -> None:
        """File the episode just played (if any) as the latest interaction, then clear the scenes
        whose human is new (``new_human`` [B] bool)."""
        if self._episode:
            episode = torch.stack(self._episode, dim=1)  # [B, T, entry]
            picks = torch.linspace(0, episode.shape[1] - 1, self.steps).round().long()
            summary = torch.cat((episode[:, picks], torch.ones(self.num_envs, self.steps, 1)), dim=-1)
            self.memory = torch.cat((self.memory[:, 1:], summary.unsqueeze(1)), dim=1)
        self._episode = []
        new = torch.as_tensor(np.asarray(new_human, bool)).reshape(self.num_envs)
        self.memory[new] = 0.0

    def state(self) -> dict[str, torch.Tensor]:
        """The memory and the episode being recorded (not yet filed: :meth:`start_episode` files it), for
        a checkpoint; :meth:`restore` puts them back."""
        episode = torch.stack(self._episode, dim=1) if self._episode else torch.zeros(self.num_envs, 0, self.entry_dim)
        return {"memory": self.memory.clone(), "episode": episode}

    def restore(self, state: dict[str, torch.Tensor]) -> None:
        """Put back a :meth:`state` of a memory of the same sizes."""
        memory, episode = state["memory"], state["episode"]
        if memory.shape != self.memory.shape:
            raise ValueError(f"interaction memory: expected a memory of shape {tuple(self.memory.shape)}, got {tuple(memory.shape)}")
        if episode.dim() != 3 or episode.shape[0] != self.num_envs or episode.shape[2] != self.entry_dim:
            raise ValueError(f"interaction memory: expected an episode of shape ({self.num_envs}, T, {self.entry_dim}), got {tuple(episode.shape)}")
        self.memory = memory.clone()
        self._episode = [step.clone() for step in episode.unbind(dim=1)]

    def push(self, observation: torch.Tensor) -> None:
        """Start step t with o_t [B, obs]."""
        entry = torch.zeros(self.num_envs, self.entry_dim)
        entry[:, : self.obs_dim] = observation
        self._episode.append(entry)

    def record(self, human_action: torch.Tensor, robot_action: torch.Tensor) -> None:
        """The actions of step t."""
        a = self.obs_dim
        self._episode[-1][:, a : a + self.human_act_dim] = human_action
        self._episode[-1][:, a + self.human_act_dim : -1] = robot_action

    def record_reward(self, reward: torch.Tensor) -> None:
        """The reward of step t."""
        self._episode[-1][:, -1] = reward.reshape(self.num_envs)


class StrategyEncoder(torch.nn.Module):
    """One remembered interaction [..., steps, entry + 1] -> its latent [..., latent] (an MLP over the
    flattened steps, LILI's and RILI's strategy encoder); zero where the interaction is absent (flag 0)."""

    def __init__(self, steps: int, entry_dim: int, hidden: tuple[int, ...], latent_dim: int) -> None:
        super().__init__()
        self.net = build_mlp(MLPConfig(steps * entry_dim, latent_dim, hidden))

    def forward(self, interaction: torch.Tensor) -> torch.Tensor:
        present = interaction[..., 0, -1:]
        return self.net(interaction.flatten(-2)) * present
