"""Within-episode adaptation of a trained PALM robot: the mechanics of the ``online-offset`` adapter.

The encoder, decoder and policy head stay frozen; only the latent the head reads changes. The
policy acts on ``z_t = mu_t + delta - bias_t``, ``mu_t`` the encoder's mean latent of the step's
window (what PALM acts on), from what the robot has seen of the person so far: its own observations
and the person's actions, never the reward. ``delta`` is one offset per person, fitted after every
step to every action of the person so far under the decoder (which predicts the person's action at
step t from the latent),

    delta <- argmin_delta  mean_s |D(mu_s + delta) - a_H,s|^2  +  prior_weight |delta|^2

by ``steps`` gradient steps of size ``lr`` from the last offset (a warm start: the sum changes by one
term a step). ``bias_t`` ([T, k], :func:`train_offsets`) is what the same fit gives on train humans
after t steps, on average: a person like the train ones then gets no offset at all (measured over
one episode; past its T steps the last row holds). What the policy knows of a person is kept across
consecutive episodes with them (``start_episode``) and forgotten for a new one.

The other within-episode candidates of docs/online-adaptation.md (a pooled latent, a posterior over
the train members, the offset without its bias) were measured and left the library; their readings
stay in that page with the commit they were measured at.
"""

from __future__ import annotations

import numpy as np
import torch

from learners.palm.modules import PALMModel
from learners.policy import TrainedPolicy
from learners.rl.rows import by_blocks
from learners.rollout import Step, play_scenes

__all__ = ["LatentOffsetPolicy", "OnlineLatentPolicy", "fit_offset", "train_offsets"]


def fit_offset(decoder: torch.nn.Module, latents: torch.Tensor, actions: torch.Tensor, offset: torch.Tensor, *,
               prior_weight: float, lr: float, steps: int, mask: torch.Tensor | None = None) -> torch.Tensor:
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
    return offset.detach()


class _History:
    """Per scene, the mean latents and the person's actions of every step seen, in one preallocated
    buffer ([B, capacity, .], doubled when full: appending is O(1), not a re-stack of every step)."""

    def __init__(self, num_envs: int, latent_dim: int, action_dim: int) -> None:
        self.latents = torch.zeros(num_envs, 128, latent_dim)
        self.actions = torch.zeros(num_envs, 128, action_dim)
        self.size = 0
        self.since = torch.zeros(num_envs, dtype=torch.long)  #: per scene: index of its person's first entry

    def append(self, latent: torch.Tensor, action: torch.Tensor) -> None:
        if self.size == self.latents.shape[1]:
            self.latents = torch.cat((self.latents, torch.zeros_like(self.latents)), 1)
            self.actions = torch.cat((self.actions, torch.zeros_like(self.actions)), 1)
        self.latents[:, self.size], self.actions[:, self.size] = latent, action
        self.size += 1

    def forget(self, rows: torch.Tensor) -> None:
        """A new person in ``rows``: their earlier entries no longer count."""
        self.since[rows] = self.size

    def seen(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Latents [B, S, k], actions [B, S, a] and the mask [B, S] of the entries of each scene's person."""
        mask = torch.arange(self.size)[None, :] >= self.since[:, None]
        return self.latents[:, : self.size], self.actions[:, : self.size], mask

    def counts(self) -> torch.Tensor:
        """[B] steps seen of each scene's person."""
        return self.size - self.since


class OnlineLatentPolicy(TrainedPolicy):
    """A trained PALM model whose head acts on ``self.estimate(mu_t)`` instead of ``mu_t``; subclasses
    say how the estimate is made and what they learn from each step (``learn``)."""

    def __init__(self, model: PALMModel, *, interactions: int = 1) -> None:
        super().__init__(model)
        self.interactions = interactions  #: consecutive episodes with one person the evaluation plays
        self.settings: dict = {}  #: what it was made with (stored beside its evaluation)
        self.history = _History(0, model.net_config.latent_dim, model.net_config.human_act_dim)
        self._last_mu: torch.Tensor | None = None
        self._last_z: torch.Tensor | None = None

    def reset(self, num_envs: int) -> None:
        super().reset(num_envs)
        self.history = _History(num_envs, self.model.net_config.latent_dim, self.model.net_config.human_act_dim)
        self._last_mu = self._last_z = None
        self.forget(torch.ones(num_envs, dtype=torch.bool))

    def start_episode(self, new_human: np.ndarray) -> None:
        new_human = np.asarray(new_human, bool)
        if new_human.shape[0] != self.num_envs or self.history.size == 0:
            self.reset(new_human.shape[0])
            return
        if new_human.all():  # every scene meets someone new: nothing seen so far counts (and the fit stays short)
            self.reset(new_human.shape[0])
            return
        fresh = torch.as_tensor(new_human)
        self.history.forget(fresh)
        self.forget(fresh)
        self.window.reset()

    def forget(self, rows: torch.Tensor) -> None:
        """A new person in ``rows`` (a bool mask): drop what was learned of the last one."""

    def estimate(self, mu: torch.Tensor) -> torch.Tensor:
        """The latent the head acts on at this step, from the window's mean latent ``mu`` [B, k]."""
        return mu

    def learn(self) -> None:
        """Called after each step's entry was added to ``self.history``."""

    @torch.no_grad()
    def act(self, observation: np.ndarray) -> np.ndarray:
        inputs = self._inputs(observation)
        keys = self.keys(observation.shape[0])
        mu = by_blocks(self.model.latent, inputs, keys)
        self._last_mu = mu
        self._last_z = self.estimate(mu)
        def shifted(observation: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
            loc, _ = self.model.actor_net.head(torch.cat((observation, latent), dim=-1))  # PALM's features: (o_t, z)
            return torch.tanh(loc)

        return by_blocks(shifted, (inputs[-1], self._last_z), keys).numpy()

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        super().observe(human_action, robot_action)
        if self._last_mu is None:
            return
        self.history.append(self._last_mu, torch.as_tensor(human_action, dtype=torch.float32))
        self.learn()

    @torch.no_grad()
    def latent(self) -> np.ndarray | None:
        return None if self._last_z is None else self._last_z.numpy()

    def latent_shift(self) -> np.ndarray | None:
        """[B, k]: how far the latent acted on at the last step is from the window's own, ``z_t - mu_t``."""
        return None if self._last_z is None else (self._last_z - self._last_mu).numpy()


class LatentOffsetPolicy(OnlineLatentPolicy):
    """``z_t = mu_t + delta - bias_t``, ``delta`` fitted online (module docstring); ``bias`` None: no
    bias (what :func:`train_offsets` measures the bias with)."""

    def __init__(self, model: PALMModel, *, prior_weight: float = 1.0, lr: float = 0.1, steps: int = 3,
                 bias: torch.Tensor | None = None, interactions: int = 1) -> None:
        self.prior_weight, self.lr, self.steps = prior_weight, lr, steps
        self.bias = bias  #: [T, k]: the train humans' mean offset after t steps (row t - 1), subtracted; None: none
        self.offset = torch.zeros(0, model.net_config.latent_dim)
        super().__init__(model, interactions=interactions)

    def forget(self, rows: torch.Tensor) -> None:
        if self.offset.shape[0] != rows.shape[0]:
            self.offset = torch.zeros(rows.shape[0], self.model.net_config.latent_dim)
        self.offset[rows] = 0.0

    def fresh(self) -> "LatentOffsetPolicy":
        """A copy with the same frozen model, settings and bias that has seen nobody yet."""
        copy = LatentOffsetPolicy(self.model, prior_weight=self.prior_weight, lr=self.lr, steps=self.steps,
                                  bias=self.bias, interactions=self.interactions)
        copy.settings = dict(self.settings)
        return copy

    def estimate(self, mu: torch.Tensor) -> torch.Tensor:
        if self.bias is None:
            return mu + self.offset
        seen = self.history.counts().clamp(max=self.bias.shape[0])
        bias = torch.where((seen > 0)[:, None], self.bias[(seen - 1).clamp(min=0)], torch.zeros_like(self.offset))
        return mu + self.offset - bias

    def learn(self) -> None:
        latents, actions, mask = self.history.seen()
        self.offset = fit_offset(self.model.decoder, latents, actions, self.offset, prior_weight=self.prior_weight,
                                 lr=self.lr, steps=self.steps, mask=mask)


def train_offsets(population, model: PALMModel, settings: dict, *, seed: int = 0) -> torch.Tensor:
    """[T, k]: the offset after t steps (row t - 1) with ``settings`` (LatentOffsetPolicy's keywords),
    averaged over one episode with every train member (rollout seed ``seed``): the bias the online
    policy subtracts, so that a person like the train ones gets no offset."""
    members = population.members("train")
    policy = LatentOffsetPolicy(model, **settings)
    sums: dict[int, torch.Tensor] = {}

    def add(step: Step, part: slice) -> None:
        sums[step.t] = sums.get(step.t, 0) + policy.offset.sum(0)  # the offset after this step's fit

    play_scenes(population, members, policy, np.arange(len(members)), seed=seed, on_step=add)
    return torch.stack([sums[t] / len(members) for t in sorted(sums)])
