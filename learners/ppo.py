"""PPO for one agent group of the assistive envs, on TorchRL (ClipPPOLoss, GAE, Adam).

The batch is what a TorchRL collector gives over :class:`~learners.envs.AssistiveTorchEnv` (or
``PettingZooWrapper``): root batch [B, T], group entries [B, T, 1, ...]. ``update`` computes GAE
on the whole batch with the group's own critic, then runs ``epochs`` passes of shuffled
mini-batches through ``ClipPPOLoss``. Reads top to bottom; every hyper-parameter has a one-line doc.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from learners.networks import ActorCriticConfig, make_actor, make_critic

__all__ = ["PPOConfig", "GroupPPO"]


@dataclass
class PPOConfig:
    lr: float = 3e-4  #: Adam learning rate of actor and critic
    gamma: float = 0.99  #: discount factor
    lmbda: float = 0.95  #: GAE's lambda
    clip_epsilon: float = 0.2  #: PPO's clip on the probability ratio
    epochs: int = 4  #: passes over each collected batch
    minibatch_size: int = 1024  #: transitions per gradient step
    entropy_coeff: float = 1e-3  #: weight of the entropy bonus
    critic_coeff: float = 0.5  #: weight of the value loss
    max_grad_norm: float = 0.5  #: gradient-norm clip
    hidden: tuple[int, ...] = (64, 64)  #: hidden layer sizes of actor and critic

    def as_dict(self) -> dict:
        return asdict(self)


class GroupPPO:
    """Actor, critic, loss and optimizer of one group (``"human"`` or ``"robot"``)."""

    def __init__(self, group: str, obs_dim: int, act_dim: int, config: PPOConfig) -> None:
        self.group = group
        self.config = config
        self.net_config = ActorCriticConfig(obs_dim, act_dim, tuple(config.hidden))
        self.actor = make_actor(group, self.net_config.actor())
        self.critic = make_critic(group, self.net_config.critic())
        self.advantage = GAE(gamma=config.gamma, lmbda=config.lmbda, value_network=self.critic, average_gae=False)
        self.advantage.set_keys(
            reward=(group, "reward"), done=(group, "done"), terminated=(group, "terminated"),
            value=(group, "state_value"), advantage=(group, "advantage"), value_target=(group, "value_target"),
        )
        self.loss = ClipPPOLoss(
            self.actor, self.critic, clip_epsilon=config.clip_epsilon, entropy_coeff=config.entropy_coeff,
            critic_coeff=config.critic_coeff, normalize_advantage=True, loss_critic_type="smooth_l1",
        )
        self.loss.set_keys(
            reward=(group, "reward"), action=(group, "action"), sample_log_prob=(group, "action_log_prob"),
            value=(group, "state_value"), done=(group, "done"), terminated=(group, "terminated"),
            advantage=(group, "advantage"), value_target=(group, "value_target"),
        )
        self.optimizer = torch.optim.Adam(self.loss.parameters(), lr=config.lr)

    def modules(self) -> dict[str, torch.nn.Module]:
        return {"actor": self.actor, "critic": self.critic}

    def update(self, batch: TensorDictBase, generator: torch.Generator | None = None) -> dict[str, float]:
        """PPO on one collected batch; returns mean losses."""
        with torch.no_grad():
            self.advantage(batch)
        flat = batch.reshape(-1)
        n = flat.shape[0]
        size = min(self.config.minibatch_size, n)
        totals = {"loss_objective": 0.0, "loss_critic": 0.0, "loss_entropy": 0.0}
        steps = 0
        for _ in range(self.config.epochs):
            order = torch.randperm(n, generator=generator)
            for start in range(0, n - size + 1, size):
                minibatch = flat[order[start : start + size]]
                losses = self.loss(minibatch)
                total = losses["loss_objective"] + losses["loss_critic"] + losses["loss_entropy"]
                self.optimizer.zero_grad()
                total.backward()
                torch.nn.utils.clip_grad_norm_(self.loss.parameters(), self.config.max_grad_norm)
                self.optimizer.step()
                for key in totals:
                    totals[key] += float(losses[key].detach())
                steps += 1
        return {key: value / max(steps, 1) for key, value in totals.items()}
