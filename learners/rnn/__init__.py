"""The ``rnn`` learner: the paper's RNN baseline (section D), a GRU over the same history window as PALM
whose final hidden state alone feeds the policy (no o_t concatenated, no latent, no prediction loss).
Its policy MLP is widened until the actor has at least PALM's parameter count (encoder, policy and
decoder), so a difference is not one of capacity. Trained by the shared trainer with PPO + BC.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from learners.api import register_learner
from learners.palm.modules import PALMNetConfig, palm_actor_parameter_count
from learners.model import FeatureActor, RobotModel, count_parameters
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["RNNConfig", "RNNLearner", "RNNModel", "RNNNetConfig"]


@dataclasses.dataclass
class RNNConfig(TrainerConfig):
    window: int = 4  #: history steps the GRU reads (PALM's)
    encoder_hidden: int = 64  #: GRU hidden size (PALM's)
    policy_hidden: int = 100  #: critic hidden size, and the policy's before widening (PALM's)
    latent_dim: int = 4  #: PALM's latent size, for the parameter count the policy is widened to


@dataclasses.dataclass(frozen=True)
class RNNNetConfig:
    obs_dim: int  #: robot observation size
    human_act_dim: int  #: human action size (history entries)
    robot_act_dim: int  #: robot action size
    window: int = 4  #: history steps
    encoder_hidden: int = 64  #: GRU hidden size
    policy_hidden: int = 100  #: critic hidden size
    latent_dim: int = 4  #: PALM's latent size (for the width match)
    actor_hidden: int = 0  #: policy hidden size; 0: the narrowest multiple-of-4 step from policy_hidden up that matches PALM

    def palm(self) -> PALMNetConfig:
        """PALM's sizes for the same env (its defaults elsewhere)."""
        return PALMNetConfig(self.obs_dim, self.human_act_dim, self.robot_act_dim, window=self.window, latent_dim=self.latent_dim,
                             encoder_hidden=self.encoder_hidden, policy_hidden=self.policy_hidden)


class RNNFeatures(nn.Module):
    """(window, o_t) -> the GRU's final hidden state over the window."""

    def __init__(self, gru: nn.GRU) -> None:
        super().__init__()
        self.gru = gru

    def forward(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        _, hidden = self.gru(history)
        return hidden[-1]


class RNNModel(RobotModel):
    net_config_class = RNNNetConfig

    def __init__(self, config: RNNNetConfig) -> None:
        super().__init__(config, config.window)
        entry = config.obs_dim + config.human_act_dim + config.robot_act_dim
        self.gru = nn.GRU(entry, config.encoder_hidden, batch_first=True)
        hidden = config.actor_hidden
        if hidden <= 0:  # widen until the actor has at least PALM's parameter count
            reference, hidden = palm_actor_parameter_count(config.palm()), config.policy_hidden
            while count_parameters(FeatureActor(RNNFeatures(self.gru), config.encoder_hidden, hidden, config.robot_act_dim)) < reference:
                hidden += 4
            self.net_config = config = dataclasses.replace(config, actor_hidden=hidden)
        self._finish(FeatureActor(RNNFeatures(self.gru), config.encoder_hidden, hidden, config.robot_act_dim), config.policy_hidden)


@register_learner
class RNNLearner(TrainedLearner):
    name = "rnn"
    config_class = RNNConfig
    model_class = RNNModel
