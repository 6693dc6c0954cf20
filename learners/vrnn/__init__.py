"""The ``vrnn`` learner: the paper's per-step-latent baseline ([28], Chung et al. 2015), mapped to PALM.

Over the history window x_1..x_w (x_t = (o_t, a^H_t, a^R_t), the last entry's actions zero, as
PALM's), a variational RNN keeps a recurrent state h: at each step a prior p(z_t | h_{t-1}), a
posterior q(z_t | x_t, h_{t-1}), a decoder p(x_t | z_t, h_{t-1}) and the recurrence
h_t = GRU(phi_x(x_t), phi_z(z_t), h_{t-1}). Its loss is the per-step ELBO, mean squared reconstruction
of x_t plus c_KL times KL(q || p), averaged over the window, weighted by lambda_pred, beside PPO + BC
(``VRNNLoss``). The policy reads the final hidden state concatenated with o_t, computed with z_t the
posterior means (so PPO's ratios are exact, as PALM's z = mu); the critic reads the same features,
detached. ``latent()`` is the posterior mean of the last step.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from learners.api import register_learner
from learners.objectives import PPOBCLoss
from learners.rl.gaussian import gaussian_params, kl_between, reparameterize
from learners.rl.mlp import MLPConfig, build_mlp
from learners.rl.knobs import knob
from learners.model import FeatureActor, RobotModel, with_dims
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["VRNNArch", "VRNNConfig", "VRNNEncoder", "VRNNLoss", "VRNNModel", "VRNNNetConfig"]


@dataclasses.dataclass
class VRNNArch:
    window: int = knob(4, low=1)  #: history steps (PALM's)
    latent_dim: int = knob(4, low=1)  #: size of each step's z (PALM's)
    encoder_hidden: int = knob(64, low=1)  #: recurrent state and feature size
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)


@dataclasses.dataclass
class VRNNConfig(VRNNArch, TrainerConfig):
    lambda_pred: float = knob(0.1, low=0)  #: weight of the per-step ELBO loss (PALM's lambda_pred)
    kl_coeff: float = knob(0.1, low=0)  #: c_KL, weight of the per-step KL in it (PALM's)


VRNNNetConfig = with_dims(VRNNArch)


class VRNNEncoder(nn.Module):
    """Window [N, w, entry] -> (final hidden [N, hidden], per-step KL [N], reconstruction error [N],
    last posterior mean [N, latent], priors' means [N, w, latent])."""

    def __init__(self, config: VRNNNetConfig) -> None:
        super().__init__()
        h, z, e = config.encoder_hidden, config.latent_dim, config.entry_dim
        self.hidden = h
        self.phi_x = build_mlp(MLPConfig(e, h, (h,)))
        self.phi_z = build_mlp(MLPConfig(z, h, ()))
        self.prior = build_mlp(MLPConfig(h, 2 * z, (h,)))
        self.posterior = build_mlp(MLPConfig(2 * h, 2 * z, (h,)))
        self.decoder = build_mlp(MLPConfig(2 * h, e, (h,)))
        self.cell = nn.GRUCell(2 * h, h)

    def forward(self, window: torch.Tensor, sample: bool = False):
        state = window.new_zeros(window.shape[0], self.hidden)
        kl, error, prior_means = 0.0, 0.0, []
        for t in range(window.shape[1]):
            x = window[:, t]
            features = self.phi_x(x)
            mu_p, log_sigma_p = gaussian_params(self.prior(state))
            mu_q, log_sigma_q = gaussian_params(self.posterior(torch.cat((features, state), dim=-1)))
            z = reparameterize(mu_q, log_sigma_q) if sample else mu_q
            z_features = self.phi_z(z)
            error = error + (self.decoder(torch.cat((z_features, state), dim=-1)) - x).pow(2).sum(-1)
            kl = kl + kl_between(mu_q, log_sigma_q, mu_p, log_sigma_p)
            prior_means.append(mu_p)
            state = self.cell(torch.cat((features, z_features), dim=-1), state)
        steps = window.shape[1]
        return state, kl / steps, error / steps, mu_q, torch.stack(prior_means, dim=1)


class VRNNFeatures(nn.Module):
    def __init__(self, encoder: VRNNEncoder) -> None:
        super().__init__()
        self.encoder = encoder

    def forward(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        state = self.encoder(history, sample=False)[0]
        return torch.cat((observation, state), dim=-1)


class VRNNModel(RobotModel):
    arch_class = VRNNArch
    in_keys = ("history", "observation")

    def __init__(self, config: VRNNNetConfig) -> None:
        super().__init__(config)
        self.encoder = VRNNEncoder(config)
        self._finish(FeatureActor(VRNNFeatures(self.encoder), config.obs_dim + config.encoder_hidden, config.policy_hidden,
                                  config.robot_act_dim), config.policy_hidden)

    def latent(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        return self.encoder(history, sample=False)[3]


class VRNNLoss(PPOBCLoss):
    """PPO + BC, and ``loss_vrnn`` = lambda_pred (reconstruction + c_KL KL), the per-step ELBO with
    sampled z (``recon`` and ``kl`` are its unweighted parts)."""

    loss_keys = ("loss_ppo", "loss_bc", "loss_vrnn")

    def __init__(self, model: Any, config: Any) -> None:
        super().__init__(model, config)
        self.encoder = model.encoder
        self.lambda_pred, self.kl_coeff = config.lambda_pred, config.kl_coeff

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        out = super().forward(tensordict)
        _, kl, error, _, _ = self.encoder(tensordict.get("history"), sample=True)  # a model input
        kl, error = kl.mean(), error.mean()
        out.set("loss_vrnn", self.lambda_pred * (error + self.kl_coeff * kl))
        out.set("recon", error.detach())
        out.set("kl", kl.detach())
        return out


@register_learner
class VRNNLearner(TrainedLearner):
    name = "vrnn"
    config_class = VRNNConfig
    model_class = VRNNModel
    loss_class = VRNNLoss
