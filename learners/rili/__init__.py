"""The ``rili`` learner: Robustly Influencing Latent Intent (Parekh et al. 2022), the paper's RILI
baseline, mapped to PALM's setting.

As :mod:`learners.lili`, an interaction is an episode and the robot meets each training human for
``interactions`` consecutive episodes; it remembers the last ``memory_interactions`` of them
(:class:`~learners.interactions.InteractionMemory`). A strategy encoder maps each remembered
interaction i to z^i (zero where absent); a partner encoder over those latents gives a Gaussian
p = N(mu_p, sigma_p) (the human's dynamics of strategies); a dynamics model (z^last, p) gives a
Gaussian over the next interaction's latent, N(mu_next, sigma_next); a decoder (o, a^R, z) -> r.
``loss_rili`` = lambda_pred (reward reconstruction of the last interaction from z^last + reward
prediction of the current one from a sampled z_next + kl_coeff KL(p || N(0, I))): rewards only, no
privileged information (RILI's: latent 10, hidden 64, KL weight 0.5). The policy acts on
(o_t, mu_next, sigma_next, mu_p) (means, so PPO's ratios are exact; PPO + BC replaces RILI's SAC);
the critic reads the same, detached. ``latent()`` is mu_next. Evaluation meets each human
``interactions`` times and scores the mean, first meeting included.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import nn

from learners.api import register_learner
from learners.interactions import StrategyEncoder, memory_entry_dim
from learners.objectives import PPOBCLoss
from learners.rl.gaussian import gaussian_params, kl_to_standard_normal, reparameterize
from learners.rl.mlp import MLPConfig, build_mlp
from learners.rl.knobs import knob
from learners.model import FeatureActor, RobotModel, with_dims
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["RILIArch", "RILIConfig", "RILILoss", "RILIModel", "RILINetConfig"]


@dataclasses.dataclass
class RILIArch:
    interactions: int = knob(4, low=1)  #: consecutive episodes with each human, in training and evaluation
    memory_interactions: int = knob(4, low=1)  #: past interactions the partner encoder reads (RILI's 4)
    memory_steps: int = knob(10, low=1)  #: evenly spaced steps kept of each interaction
    latent_dim: int = knob(10, low=1)  #: size of each z (RILI's)
    encoder_hidden: int = knob(64, low=1)  #: hidden size of the encoders, dynamics and decoder (RILI's)
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)


@dataclasses.dataclass
class RILIConfig(RILIArch, TrainerConfig):
    lambda_pred: float = knob(0.1, low=0)  #: weight of RILI's loss (PALM's lambda_pred)
    kl_coeff: float = knob(0.5, low=0)  #: weight of KL(p || N(0, I)) inside it (RILI's)


RILINetConfig = with_dims(RILIArch)


class RILIParts(nn.Module):
    """Memory [N, n, steps, entry + 1] -> (z of each interaction [N, n, z], partner (mu_p, log_sigma_p),
    next-interaction (mu_next, log_sigma_next)); ``sample`` draws p before the dynamics."""

    def __init__(self, config: RILINetConfig) -> None:
        super().__init__()
        h, z = config.encoder_hidden, config.latent_dim
        entry = memory_entry_dim(config.obs_dim, config.human_act_dim, config.robot_act_dim)
        self.strategy = StrategyEncoder(config.memory_steps, entry, (h, h), z)
        self.partner = build_mlp(MLPConfig(config.memory_interactions * z, 2 * z, (h,)))
        self.dynamics = build_mlp(MLPConfig(2 * z, 2 * z, (h,)))

    def forward(self, memory: torch.Tensor, sample: bool = False):
        latents = self.strategy(memory)
        mu_p, log_sigma_p = gaussian_params(self.partner(latents.flatten(-2)))
        p = reparameterize(mu_p, log_sigma_p) if sample else mu_p
        mu_next, log_sigma_next = gaussian_params(self.dynamics(torch.cat((latents[:, -1], p), dim=-1)))
        return latents, (mu_p, log_sigma_p), (mu_next, log_sigma_next)


class RILIFeatures(nn.Module):
    def __init__(self, parts: RILIParts) -> None:
        super().__init__()
        self.parts = parts

    def forward(self, memory: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        _, (mu_p, _), (mu_next, log_sigma_next) = self.parts(memory)
        return torch.cat((observation, mu_next, log_sigma_next.exp(), mu_p), dim=-1)


class RILIModel(RobotModel):
    arch_class = RILIArch
    in_keys = ("memory", "observation")

    def __init__(self, config: RILINetConfig) -> None:
        super().__init__(config)
        h, z = config.encoder_hidden, config.latent_dim
        self.parts = RILIParts(config)
        self.decoder = build_mlp(MLPConfig(config.obs_dim + config.robot_act_dim + z, 1, (h, h)))
        self._finish(FeatureActor(RILIFeatures(self.parts), config.obs_dim + 3 * z, config.policy_hidden, config.robot_act_dim),
                     config.policy_hidden)

    def latent(self, memory: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        return self.parts(memory)[2][0]

    def checkpoint_modules(self) -> dict[str, nn.Module]:
        return {**super().checkpoint_modules(), "decoder": self.decoder}


class RILILoss(PPOBCLoss):
    """PPO + BC, and ``loss_rili`` = lambda_pred (``recon`` + ``pred`` + kl_coeff ``kl``): ``recon`` the
    squared error of the last remembered interaction's rewards decoded from its z (over interactions
    present), ``pred`` that of the current reward decoded from a sampled next latent, ``kl`` the
    partner Gaussian's KL to N(0, I) (summed over its dimensions, averaged over the batch)."""

    @dataclasses.dataclass
    class _AcceptedKeys(PPOBCLoss._AcceptedKeys):
        reward: NestedKey = "reward"  #: r_t, what the sampled next latent decodes to

    default_keys = _AcceptedKeys
    loss_keys = ("loss_ppo", "loss_bc", "loss_rili")

    def __init__(self, model: Any, config: Any) -> None:
        super().__init__(model, config)
        self.parts, self.decoder = model.parts, model.decoder
        self.lambda_pred, self.kl_coeff = config.lambda_pred, config.kl_coeff
        c = model.net_config
        self._obs, self._robot = slice(0, c.obs_dim), slice(c.obs_dim + c.human_act_dim, c.obs_dim + c.human_act_dim + c.robot_act_dim)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        out = super().forward(tensordict)
        keys = self.tensor_keys
        memory = tensordict.get("memory")  # the model's inputs, under its in_keys
        latents, (mu_p, log_sigma_p), (mu_next, log_sigma_next) = self.parts(memory, sample=True)
        last = memory[:, -1]  # [N, steps, entry + 1]
        z_last = latents[:, -1:].expand(-1, last.shape[1], -1)
        decoded = self.decoder(torch.cat((last[..., self._obs], last[..., self._robot], z_last), dim=-1)).squeeze(-1)
        present = last[..., -1]
        recon = ((decoded - last[..., -2]).pow(2) * present).sum() / present.sum().clamp(min=1.0)
        z_next = reparameterize(mu_next, log_sigma_next)
        predicted = self.decoder(torch.cat((tensordict.get("observation"), tensordict.get(keys.action), z_next), dim=-1))
        pred = (predicted - tensordict.get(keys.reward).reshape(-1, 1)).pow(2).mean()
        kl = kl_to_standard_normal(mu_p, log_sigma_p).mean()
        out.set("loss_rili", self.lambda_pred * (recon + pred + self.kl_coeff * kl))
        out.update({"recon": recon.detach(), "pred": pred.detach(), "kl": kl.detach()})
        return out


@register_learner
class RILILearner(TrainedLearner):
    name = "rili"
    config_class = RILIConfig
    model_class = RILIModel
    loss_class = RILILoss
