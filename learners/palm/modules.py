"""PALM's networks: a recurrent VAE encoder over the history window, a decoder that predicts the
human's next action from the latent, and the robot policy on concat(o_t, z_t) (:class:`PALMModel`).

Sizes follow the paper (section D): window w = 4, latent size 4, decoder a 3-layer MLP with hidden
size 12, base policy hidden size 100. The encoder is a GRU whose final hidden state feeds two
linear heads, mu and log sigma (a sentence-VAE-style encoder, Bowman et al. 2016).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from learners.rl.knobs import knob
from learners.model import FEATURES, FeatureActor, RobotModel, count_parameters, with_dims
from learners.rl.gaussian import LOG_SIGMA_RANGE, reparameterize
from learners.rl.mlp import MLPConfig, build_mlp

__all__ = ["PALMArch", "PALMNetConfig", "HistoryEncoder", "ActionDecoder", "PALMFeatures", "PALMModel", "palm_actor_parameter_count"]


@dataclass
class PALMArch:
    """Sizes of PALM's networks (PALM's config inherits them; with the env's sizes, ``PALMNetConfig``)."""

    window: int = knob(4, low=1)  #: history steps the encoder reads (the paper: 4)
    latent_dim: int = knob(4, low=1)  #: size of z (the paper: 4; 16 was as good and steadier over seeds on itch D1, docs/paper-claims.md)
    encoder_hidden: int = knob(64, low=1)  #: GRU hidden size
    encoder_layers: int = knob(1, low=1)  #: GRU layers
    decoder_hidden: int = knob(12, low=1)  #: hidden size of the 3-layer decoder (the paper: 12)
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (the paper: 100)
    latent_policy_gradients: bool = True  #: whether the policy's loss trains the encoder too (False: L_pred alone)
    #: std (per dimension) of an offset drawn per training episode and scene and added to the latent the
    #: policy and critic read, so the head is trained for shifted latents (issue 23's candidate 3); 0: the paper's PALM
    latent_offset_std: float = knob(0.0, low=0)


PALMNetConfig = with_dims(PALMArch)


class HistoryEncoder(nn.Module):
    """Window [N, w, entry] -> (mu, log_sigma, z), each [N, latent]; z is sampled in training mode. In
    two parts, as the model's feature pass writes them: ``summary`` (the GRU's final hidden state,
    ``"encoder_state"``) and ``heads`` (the Gaussian read off it)."""

    def __init__(self, config: PALMNetConfig) -> None:
        super().__init__()
        self.gru = nn.GRU(config.entry_dim, config.encoder_hidden, num_layers=config.encoder_layers, batch_first=True)
        self.mu = nn.Linear(config.encoder_hidden, config.latent_dim)
        self.log_sigma = nn.Linear(config.encoder_hidden, config.latent_dim)

    def forward(self, window: torch.Tensor, sample: bool | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.heads(self.summary(window), sample)

    def summary(self, window: torch.Tensor) -> torch.Tensor:
        """The GRU's final hidden state over the window [N, hidden]."""
        _, hidden = self.gru(window)
        return hidden[-1]

    def mean(self, summary: torch.Tensor) -> torch.Tensor:
        """mu, the policy's latent, from the summary."""
        return self.mu(summary)

    def heads(self, summary: torch.Tensor, sample: bool | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(mu, log_sigma, z) from the summary; z sampled when ``sample`` (default: in training mode)."""
        mu, log_sigma = self.mu(summary), self.log_sigma(summary).clamp(*LOG_SIGMA_RANGE)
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
    """(window, o_t[, offset]) -> concat(o_t, mu_t [+ offset]): the policy and critic read the encoder's
    mean latent (z = mu, so PPO's ratios are exact; the VAE's sampling lives in the prediction loss),
    shifted by the episode's offset in training rollouts that draw one (``latent_offset_std`` > 0; the
    offset is an input the batch stores, so the loss reads the latent the rollout acted on). With
    ``policy_gradients=False`` the latent is detached: only L_pred trains the encoder."""

    def __init__(self, encoder: HistoryEncoder, policy_gradients: bool = True) -> None:
        super().__init__()
        self.encoder, self.policy_gradients = encoder, policy_gradients

    def forward(self, history: torch.Tensor, observation: torch.Tensor, latent_offset: torch.Tensor | None = None) -> torch.Tensor:
        return self.from_latent(observation, self.encoder(history, sample=False)[0], latent_offset)

    def from_latent(self, observation: torch.Tensor, latent: torch.Tensor, latent_offset: torch.Tensor | None = None) -> torch.Tensor:
        """concat(o_t, mu_t [+ offset]) from a given mean latent."""
        latent = latent if self.policy_gradients else latent.detach()
        return torch.cat((observation, latent if latent_offset is None else latent + latent_offset), dim=-1)

    def pass_op(self, offset: bool = False) -> TensorDictSequential:
        """The feature pass on a TensorDict: ``history`` to ``encoder_state`` (the GRU's, which L_pred
        reads too), to ``latent`` (mu), with ``observation`` (and ``latent_offset``) to ``features``."""
        return TensorDictSequential(
            TensorDictModule(self.encoder, in_keys=["history"], out_keys=["encoder_state"], method="summary"),
            TensorDictModule(self.encoder, in_keys=["encoder_state"], out_keys=["latent"], method="mean"),
            TensorDictModule(self, in_keys=["observation", "latent"] + ["latent_offset"] * offset, out_keys=[FEATURES],
                             method="from_latent"),
        )


def _palm_actor(config: PALMNetConfig, encoder: HistoryEncoder) -> FeatureActor:
    features = PALMFeatures(encoder, config.latent_policy_gradients)
    return FeatureActor(features, config.obs_dim + config.latent_dim, config.policy_hidden, config.robot_act_dim)


class PALMModel(RobotModel):
    """Encoder, decoder, the policy pi(o_t, z_t) and a critic on the same features (z detached, so only
    the actor's loss and L_pred shape the encoder)."""

    arch_class = PALMArch
    in_keys = ("history", "observation")

    def __init__(self, config: PALMNetConfig) -> None:
        super().__init__(config)
        offset = config.latent_offset_std > 0
        if offset:  # the training rollout's offsets are an input of its own (training_inputs)
            self.in_keys = (*type(self).in_keys, "latent_offset")
        self.encoder = HistoryEncoder(config)
        self.decoder = ActionDecoder(config)
        actor = _palm_actor(config, self.encoder)
        self._finish(actor, config.policy_hidden, features_op=actor.features.pass_op(offset))

    def latent(self, history: torch.Tensor, observation: torch.Tensor, latent_offset: torch.Tensor | None = None) -> torch.Tensor:
        return self.encoder(history, sample=False)[0]

    def training_inputs(self, env: Any) -> tuple[torch.Tensor, ...]:
        """Each training scene's latent offset for its episode: ``latent_offset_std`` times standard
        normals from the scene's own ``latent-offset`` stream (the same all episode; a chunked rollout
        draws the same)."""
        std, size = self.net_config.latent_offset_std, self.net_config.latent_dim
        offsets = np.stack([rng.standard_normal(size) for rng in env.episode_generators("latent-offset")])
        return (torch.as_tensor(std * offsets, dtype=torch.float32),)

    def checkpoint_modules(self) -> dict[str, nn.Module]:
        return {**super().checkpoint_modules(), "decoder": self.decoder}


def palm_actor_parameter_count(config: PALMNetConfig) -> int:
    """Parameters of PALM's policy with its encoder, plus its decoder (what baselines are sized to)."""
    return count_parameters(_palm_actor(config, HistoryEncoder(config))) + count_parameters(ActionDecoder(config))
