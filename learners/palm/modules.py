"""PALM's networks: a recurrent VAE encoder over the history window, a decoder that predicts the
human's next action from the latent, and the robot policy on concat(o_t, z_t) (:class:`PALMModel`).

Sizes follow the paper (section D): window w = 4, latent size 4, decoder a 3-layer MLP with hidden
size 12, base policy hidden size 100. The encoder is a GRU whose final hidden state feeds two
linear heads, mu and log sigma (a sentence-VAE-style encoder, Bowman et al. 2016).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from learners.knobs import knob
from learners.model import FeatureActor, RobotModel, count_parameters, with_dims
from learners.rl.gaussian import LOG_SIGMA_RANGE, reparameterize
from learners.rl.mlp import MLPConfig, build_mlp
from learners.rl.shared_passes import shared

__all__ = ["PALMArch", "PALMNetConfig", "HistoryEncoder", "ActionDecoder", "PALMFeatures", "PALMModel", "palm_actor_parameter_count"]


@dataclass
class PALMArch:
    """Sizes of PALM's networks (PALM's config inherits them; with the env's sizes, ``PALMNetConfig``)."""

    window: int = knob(4, low=1)  #: history steps the encoder reads (the paper: 4)
    latent_dim: int = knob(4, low=1)  #: size of z (the paper: 4)
    encoder_hidden: int = knob(64, low=1)  #: GRU hidden size
    encoder_layers: int = knob(1, low=1)  #: GRU layers
    decoder_hidden: int = knob(12, low=1)  #: hidden size of the 3-layer decoder (the paper: 12)
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (the paper: 100)
    latent_policy_gradients: bool = True  #: whether the policy's loss trains the encoder too (False: L_pred alone)


PALMNetConfig = with_dims(PALMArch)


class HistoryEncoder(nn.Module):
    """Window [N, w, entry] -> (mu, log_sigma, z), each [N, latent]; z is sampled in training mode."""

    def __init__(self, config: PALMNetConfig) -> None:
        super().__init__()
        self.gru = nn.GRU(config.entry_dim, config.encoder_hidden, num_layers=config.encoder_layers, batch_first=True)
        self.mu = nn.Linear(config.encoder_hidden, config.latent_dim)
        self.log_sigma = nn.Linear(config.encoder_hidden, config.latent_dim)

    def forward(self, window: torch.Tensor, sample: bool | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        _, hidden = shared(self.gru, window)  # one GRU pass for the policy's features and L_pred
        final = hidden[-1]
        mu, log_sigma = self.mu(final), self.log_sigma(final).clamp(*LOG_SIGMA_RANGE)
        sample = self.training if sample is None else sample
        z = reparameterize(mu, log_sigma) if sample else mu
        return mu, log_sigma, z


class ActionDecoder(nn.Module):
    """z [N, latent] -> the predicted next human action [N, act_H] (a 3-layer MLP)."""

    def __init__(self, config: PALMNetConfig) -> None:
        super().__init__()
        h = config.decoder_hidden
        self.net = build_mlp(MLPConfig(config.latent_dim, config.human_act_dim, (h, h)))

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.net(z)


class PALMFeatures(nn.Module):
    """(window, o_t) -> concat(o_t, mu_t): the policy and critic read the encoder's mean latent (z = mu,
    so PPO's ratios are exact; the VAE's sampling lives in the prediction loss). With
    ``policy_gradients=False`` the latent is detached: only L_pred trains the encoder."""

    def __init__(self, encoder: HistoryEncoder, policy_gradients: bool = True) -> None:
        super().__init__()
        self.encoder, self.policy_gradients = encoder, policy_gradients

    def forward(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        mu, _, _ = self.encoder(history, sample=False)
        return torch.cat((observation, mu if self.policy_gradients else mu.detach()), dim=-1)


def _palm_actor(config: PALMNetConfig, encoder: HistoryEncoder) -> FeatureActor:
    features = PALMFeatures(encoder, config.latent_policy_gradients)
    return FeatureActor(features, config.obs_dim + config.latent_dim, config.policy_hidden, config.robot_act_dim)


class PALMModel(RobotModel):
    """Encoder, decoder, the policy pi(o_t, z_t) and a critic on the same features (z detached, so only
    the actor's loss and L_pred shape the encoder)."""

    arch_class = PALMArch

    def __init__(self, config: PALMNetConfig) -> None:
        super().__init__(config, config.window)
        self.encoder = HistoryEncoder(config)
        self.decoder = ActionDecoder(config)
        self._finish(_palm_actor(config, self.encoder), config.policy_hidden)

    def latent(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        return self.encoder(history, sample=False)[0]

    def checkpoint_modules(self) -> dict[str, nn.Module]:
        return {**super().checkpoint_modules(), "decoder": self.decoder}


def palm_actor_parameter_count(config: PALMNetConfig) -> int:
    """Parameters of PALM's policy with its encoder, plus its decoder (what baselines are sized to)."""
    return count_parameters(_palm_actor(config, HistoryEncoder(config))) + count_parameters(ActionDecoder(config))
