"""PPO on TorchRL, the one implementation of the project: the clipped loss, its mini-batch passes, and
one agent group's actor-critic for co-optimization.

- :class:`PPOConfig`: every PPO hyper-parameter, each with a one-line doc and its valid range;
- :func:`clip_ppo_loss`: TorchRL's ``ClipPPOLoss`` built from a config (its value loss, entropy and
  critic weights);
- :func:`ppo_objective`: L_clip + c_V L_V - c_H H from the loss's ``loss_*`` terms, summed in that order;
- :func:`ppo_update`: ``epochs`` passes of shuffled mini-batches through any loss module, each step
  a sum of the module's named ``loss_*`` terms, a gradient-norm clip and an optimizer step;
- :class:`GroupPPO`: GAE + the above for one group (``"human"`` or ``"robot"``) of a batch that a
  TorchRL collector gives over :class:`~learners.rl.torch_env.AssistiveTorchEnv` (root batch
  [B, T], group entries [B, T, 1, ...]).

Robot learners use the same loss and update through :mod:`learners.trainer`, with their own
advantages (computed on the frozen-human rollout) and their own extra terms.
"""

from __future__ import annotations

from typing import Callable, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.modules import ProbabilisticActor, ValueOperator
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from learners.rl.networks import ActorCriticConfig, make_actor, make_critic
from learners.rl.ppo_config import PPOConfig

__all__ = ["PPOConfig", "GroupPPO", "clip_ppo_loss", "ppo_objective", "ppo_update"]


def clip_ppo_loss(
    actor: ProbabilisticActor, critic: ValueOperator, *, clip_epsilon: float, entropy_coeff: float, critic_coeff: float,
    critic_loss: str = "smooth_l1",
) -> ClipPPOLoss:
    """TorchRL's clipped PPO loss with normalized advantages (the entropy of the TanhNormal is estimated
    from one sample, TorchRL's default, so each call draws from torch's RNG)."""
    return ClipPPOLoss(actor, critic, clip_epsilon=clip_epsilon, entropy_coeff=entropy_coeff, critic_coeff=critic_coeff,
                       normalize_advantage=True, loss_critic_type=critic_loss)


def ppo_objective(terms: TensorDictBase) -> torch.Tensor:
    """L_clip + c_V L_V - c_H H, from ``ClipPPOLoss``'s output (the weights are already in its terms)."""
    return terms["loss_objective"] + terms["loss_critic"] + terms["loss_entropy"]


def ppo_update(
    loss: Callable[[TensorDictBase], TensorDictBase],
    batch: TensorDictBase,
    optimizer: torch.optim.Optimizer,
    *,
    epochs: int,
    minibatch_size: int,
    max_grad_norm: float,
    loss_keys: Sequence[str],
    generator: torch.Generator | None = None,
) -> dict[str, float]:
    """``epochs`` passes over the flat ``batch`` in shuffled mini-batches of ``minibatch_size``; each step
    minimises the sum of ``loss_keys`` (in that order) of ``loss(minibatch)``. Returns the mean of every
    scalar the loss reports, over the steps taken."""
    n = batch.shape[0]
    size = max(1, min(minibatch_size, n))
    parameters = [p for group in optimizer.param_groups for p in group["params"]]
    totals: dict[str, float] = {}
    steps = 0
    for _ in range(epochs):
        # one gather per pass, then slices: the same rows as batch[order[start:start + size]], without a
        # gather of every key per mini-batch
        shuffled = batch[torch.randperm(n, generator=generator)]
        for start in range(0, n - size + 1, size):
            terms = loss(shuffled[start : start + size])
            total = terms[loss_keys[0]]
            for key in loss_keys[1:]:
                total = total + terms[key]
            optimizer.zero_grad()
            total.backward()
            torch.nn.utils.clip_grad_norm_(parameters, max_grad_norm)
            optimizer.step()
            for key, value in terms.items():
                if value.numel() == 1:
                    totals[key] = totals.get(key, 0.0) + float(value.detach())
            steps += 1
    return {key: value / max(steps, 1) for key, value in totals.items()}


class GroupPPO:
    """Actor, critic, loss and optimizer of one group (``"human"`` or ``"robot"``): MLPs of ``hidden``
    sizes, updated in mini-batches of ``minibatch_size`` transitions."""

    def __init__(self, group: str, obs_dim: int, act_dim: int, config: PPOConfig, *, hidden: Sequence[int] = (64, 64),
                 minibatch_size: int = 1024) -> None:
        self.group = group
        self.config, self.minibatch_size = config.ppo(), minibatch_size
        self.net_config = ActorCriticConfig(obs_dim, act_dim, tuple(hidden))
        self.actor = make_actor(group, self.net_config.actor())
        self.critic = make_critic(group, self.net_config.critic())
        self.advantage = GAE(gamma=config.gamma, lmbda=config.lmbda, value_network=self.critic, average_gae=False)
        self.advantage.set_keys(
            reward=(group, "reward"), done=(group, "done"), terminated=(group, "terminated"),
            value=(group, "state_value"), advantage=(group, "advantage"), value_target=(group, "value_target"),
        )
        self.loss = clip_ppo_loss(self.actor, self.critic, clip_epsilon=config.clip_epsilon, entropy_coeff=config.entropy_coeff,
                                  critic_coeff=config.critic_coeff, critic_loss=config.critic_loss)
        self.loss.set_keys(
            reward=(group, "reward"), action=(group, "action"), sample_log_prob=(group, "action_log_prob"),
            value=(group, "state_value"), done=(group, "done"), terminated=(group, "terminated"),
            advantage=(group, "advantage"), value_target=(group, "value_target"),
        )
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=config.lr)

    def modules(self) -> dict[str, torch.nn.Module]:
        return {"actor": self.actor, "critic": self.critic}

    def update(self, batch: TensorDictBase, generator: torch.Generator | None = None) -> dict[str, float]:
        """GAE with the group's critic, then PPO on the batch; returns the mean of each loss term."""
        with torch.no_grad():
            self.advantage(batch)
        means = ppo_update(self.loss, batch.reshape(-1), self.optimizer, epochs=self.config.epochs,
                           minibatch_size=self.minibatch_size, max_grad_norm=self.config.max_grad_norm,
                           loss_keys=("loss_objective", "loss_critic", "loss_entropy"), generator=generator)
        return {key: means[key] for key in ("loss_objective", "loss_critic", "loss_entropy")}
