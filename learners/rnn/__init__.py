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
from learners.rl.knobs import knob
from learners.model import FeatureActor, RobotModel, count_parameters, with_dims
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["RNNArch", "RNNConfig", "RNNLearner", "RNNModel", "RNNNetConfig"]


@dataclasses.dataclass
class RNNArch:
    window: int = knob(4, low=1)  #: history steps the GRU reads (PALM's)
    encoder_hidden: int = knob(64, low=1)  #: GRU hidden size (PALM's)
    policy_hidden: int = knob(100, low=1)  #: critic hidden size, and the policy's before widening (PALM's)
    latent_dim: int = knob(4, low=1)  #: PALM's latent size, for the parameter count the policy is widened to
    actor_hidden: int = knob(0, low=0)  #: policy hidden size; 0: the narrowest multiple-of-4 step from policy_hidden up that matches PALM


@dataclasses.dataclass
class RNNConfig(RNNArch, TrainerConfig):
    pass


RNNNetConfig = with_dims(RNNArch)


def palm_sizes(config: RNNNetConfig) -> PALMNetConfig:
    """PALM's sizes for the same env (its defaults elsewhere)."""
    return PALMNetConfig(config.obs_dim, config.human_act_dim, config.robot_act_dim, window=config.window, latent_dim=config.latent_dim,
                         encoder_hidden=config.encoder_hidden, policy_hidden=config.policy_hidden)


class RNNFeatures(nn.Module):
    """(window, o_t) -> the GRU's final hidden state over the window."""

    def __init__(self, gru: nn.GRU) -> None:
        super().__init__()
        self.gru = gru

    def forward(self, history: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        _, hidden = self.gru(history)
        return hidden[-1]


class RNNModel(RobotModel):
    arch_class = RNNArch
    in_keys = ("history", "observation")

    def __init__(self, config: RNNNetConfig) -> None:
        super().__init__(config)
        entry = config.obs_dim + config.human_act_dim + config.robot_act_dim
        self.gru = nn.GRU(entry, config.encoder_hidden, batch_first=True)
        hidden = config.actor_hidden
        if hidden <= 0:  # widen until the actor has at least PALM's parameter count
            reference, hidden = palm_actor_parameter_count(palm_sizes(config)), config.policy_hidden
            while count_parameters(FeatureActor(RNNFeatures(self.gru), config.encoder_hidden, hidden, config.robot_act_dim)) < reference:
                hidden += 4
            self.net_config = config = dataclasses.replace(config, actor_hidden=hidden)
        self._finish(FeatureActor(RNNFeatures(self.gru), config.encoder_hidden, hidden, config.robot_act_dim), config.policy_hidden)


@register_learner
class RNNLearner(TrainedLearner):
    name = "rnn"
    config_class = RNNConfig
    model_class = RNNModel
