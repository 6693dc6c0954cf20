"""Within-episode adaptation of a trained PALM robot: an online latent offset (issue 23, candidate 1 of
docs/online-adaptation.md).

The encoder, decoder and policy head stay frozen. The policy acts on ``mu_t + delta``: ``mu_t`` the
encoder's mean latent of the 4-step window (what PALM acts on), ``delta`` one offset per person,
fitted after every step to every action of the person seen so far under the decoder, which predicts
the person's action at step t from the latent:

    delta <- argmin_delta  mean_s |D(mu_s + delta) - a_H,s|^2  +  prior_weight |delta|^2

by ``steps`` gradient steps of size ``lr`` from the last offset (a warm start: the sum changes by one
term a step). ``max_norm`` caps ``|delta|``, e.g. at the train members' latent spread, so the head never
sees a latent far from where it was trained. The offset and the person's actions are kept across
consecutive episodes with the same person (``start_episode``) and forgotten for a new one. It reads
only what the robot sees: the person's actions and its own observations, never the reward.
"""

from __future__ import annotations

import numpy as np
import torch

from learners.palm.modules import PALMModel
from learners.rl.rows import by_blocks
from learners.policy import TrainedPolicy

__all__ = ["LatentOffsetPolicy", "fit_offset"]


def fit_offset(decoder: torch.nn.Module, latents: torch.Tensor, actions: torch.Tensor, offset: torch.Tensor, *,
               prior_weight: float, lr: float, steps: int, max_norm: float | None = None,
               mask: torch.Tensor | None = None) -> torch.Tensor:
    """``steps`` gradient steps on each row's offset ([B, k]) for latents [B, S, k] and the actions [B, S, a]
    they should explain (``mask`` [B, S]: which of the S entries are real); the decoder is not changed."""
    offset = offset.detach().clone().requires_grad_(True)
    weights = torch.ones(latents.shape[:2]) if mask is None else mask.float()
    counts = weights.sum(1).clamp(min=1.0)
    for _ in range(steps):
        error = (decoder(latents + offset[:, None, :]) - actions).pow(2).sum(-1)
        loss = ((error * weights).sum(1) / counts + prior_weight * offset.pow(2).sum(-1)).sum()
        (grad,) = torch.autograd.grad(loss, offset)
        with torch.no_grad():
            offset -= lr * grad
            if max_norm is not None:
                norms = offset.norm(dim=-1, keepdim=True).clamp(min=1e-12)
                offset *= torch.clamp(max_norm / norms, max=1.0)
    return offset.detach()


class LatentOffsetPolicy(TrainedPolicy):
    """A trained PALM model acting on ``mu_t + delta`` with ``delta`` fitted online (module docstring)."""

    def __init__(self, model: PALMModel, *, prior_weight: float = 1.0, lr: float = 0.1, steps: int = 3,
                 max_norm: float | None = None, interactions: int = 1) -> None:
        super().__init__(model)
        self.prior_weight, self.lr, self.steps, self.max_norm = prior_weight, lr, steps, max_norm
        self.interactions = interactions  #: consecutive episodes with one person the evaluation plays
        self.offset = torch.zeros(0, model.net_config.latent_dim)
        self._latents: list[torch.Tensor] = []  # mu_s of every step seen, [B, k] each
        self._actions: list[torch.Tensor] = []  # the person's action at that step, [B, a] each
        self._since = torch.zeros(0, dtype=torch.long)  # per scene: index of its person's first entry
        self._last_mu: torch.Tensor | None = None

    def reset(self, num_envs: int) -> None:
        super().reset(num_envs)
        self.offset = torch.zeros(num_envs, self.model.net_config.latent_dim)
        self._latents, self._actions, self._last_mu = [], [], None
        self._since = torch.zeros(num_envs, dtype=torch.long)

    def start_episode(self, new_human: np.ndarray) -> None:
        new_human = np.asarray(new_human, bool)
        if new_human.shape[0] != self.num_envs or not self._latents:
            self.reset(new_human.shape[0])
            return
        fresh = torch.as_tensor(new_human)
        self.offset[fresh] = 0.0
        self._since[fresh] = len(self._latents)  # a new person: forget the last one's actions
        self.window.reset()

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        inputs = self._inputs(observation)
        keys = self.keys(observation.shape[0])
        mu = by_blocks(self.model.latent, inputs, keys)
        self._last_mu = mu
        head = self.model.actor_net

        def shifted(observation: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
            loc, _ = head.extract(head.body(torch.cat((observation, latent), dim=-1)))
            return torch.tanh(loc)

        return by_blocks(shifted, (inputs[-1], mu + self.offset), keys).numpy()

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        super().observe(human_action, robot_action)
        if self._last_mu is None:
            return
        self._latents.append(self._last_mu)
        self._actions.append(torch.as_tensor(human_action, dtype=torch.float32))
        latents, actions = torch.stack(self._latents, 1), torch.stack(self._actions, 1)
        mask = torch.arange(latents.shape[1])[None, :] >= self._since[:, None]
        self.offset = fit_offset(self.model.decoder, latents, actions, self.offset, prior_weight=self.prior_weight,
                                 lr=self.lr, steps=self.steps, max_norm=self.max_norm, mask=mask)

    @torch.no_grad()
    def latent(self) -> np.ndarray | None:
        return None if self._last_mu is None else (self._last_mu + self.offset).numpy()
