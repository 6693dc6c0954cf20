"""PALM's loss terms as TorchRL-style modules: a TensorDict in, ``loss_*`` terms out.

- :class:`PredictionLoss`: L_pred = E ||D(z) - a^H_t||^2 + c_KL * KL(q(z | window) || N(0, I)), with
  z from the encoder over the robot's history window (seed, Eq. 2 and section D.2);
- :class:`BehaviourCloningLoss`: L_BC = E ||a^exp_t - a^R_t||^2, a^R_t the policy's deterministic
  action on the on-policy state and a^exp_t the member expert's action there (DAgger labels);
- :func:`gaussian_kl`: KL of a diagonal Gaussian from the standard normal, per sample.

The PPO term is TorchRL's ``ClipPPOLoss``; PALM weighs the three as
lambda_pred L_pred + lambda_PPO L_PPO + lambda_BC L_BC (0.1 / 0.1 / 1 in the paper).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from learners.palm.modules import ActionDecoder, HistoryEncoder

__all__ = ["gaussian_kl", "PredictionLoss", "BehaviourCloningLoss"]


def gaussian_kl(mu: torch.Tensor, log_sigma: torch.Tensor) -> torch.Tensor:
    """KL(N(mu, sigma^2) || N(0, I)) summed over the last dim: 0.5 sum(mu^2 + sigma^2 - 1 - log sigma^2)."""
    return 0.5 * (mu.pow(2) + (2 * log_sigma).exp() - 1.0 - 2 * log_sigma).sum(-1)


class PredictionLoss(nn.Module):
    """Predict the human's action at step t from the window ending at o_t."""

    def __init__(
        self,
        encoder: HistoryEncoder,
        decoder: ActionDecoder,
        kl_coeff: float = 0.1,
        history_key: tuple[str, str] = ("robot", "history"),
        target_key: tuple[str, str] = ("human", "action"),
    ) -> None:
        super().__init__()
        self.encoder, self.decoder = encoder, decoder
        self.kl_coeff = kl_coeff
        self.history_key, self.target_key = history_key, target_key

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        window = tensordict.get(self.history_key)
        window = window.reshape(-1, *window.shape[-2:])
        target = tensordict.get(self.target_key).reshape(window.shape[0], -1)
        mu, log_sigma, z = self.encoder(window)
        error = (self.decoder(z) - target).pow(2).sum(-1).mean()
        kl = gaussian_kl(mu, log_sigma).mean()
        return TensorDict({"loss_pred": error, "loss_kl": self.kl_coeff * kl, "kl": kl.detach()}, batch_size=[])


class BehaviourCloningLoss(nn.Module):
    """Squared distance between the policy's deterministic action and the expert's."""

    def __init__(
        self, action_key: tuple[str, str] = ("robot", "loc"), expert_key: tuple[str, str] = ("robot", "expert_action")
    ) -> None:
        super().__init__()
        self.action_key, self.expert_key = action_key, expert_key

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        # the policy's mode-like action is tanh of its Gaussian's mean (see learners.mlp)
        action = torch.tanh(tensordict.get(self.action_key))
        expert = tensordict.get(self.expert_key).reshape(action.shape)
        return TensorDict({"loss_bc": (expert - action).pow(2).sum(-1).mean()}, batch_size=[])
