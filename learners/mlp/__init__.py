"""The ``mlp`` learner: no history, pi(o_t), the paper's MLP baseline (section D); PPO + BC by the
shared trainer."""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from learners.api import register_learner
from learners.model import FeatureActor, RobotModel
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["MLPLearner", "MLPLearnerConfig", "MLPModel", "MLPNetConfig"]


@dataclasses.dataclass
class MLPLearnerConfig(TrainerConfig):
    policy_hidden: int = 100  #: policy and critic hidden size (PALM's)


@dataclasses.dataclass(frozen=True)
class MLPNetConfig:
    obs_dim: int  #: robot observation size
    human_act_dim: int  #: human action size (unused by the network; kept for the policy's bookkeeping)
    robot_act_dim: int  #: robot action size
    policy_hidden: int = 100  #: policy and critic hidden size


class ObservationFeatures(nn.Module):
    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation


class MLPModel(RobotModel):
    net_config_class = MLPNetConfig

    def __init__(self, config: MLPNetConfig) -> None:
        super().__init__(config, window=0)
        self._finish(FeatureActor(ObservationFeatures(), config.obs_dim, config.policy_hidden, config.robot_act_dim), config.policy_hidden)


@register_learner
class MLPLearner(TrainedLearner):
    name = "mlp"
    config_class = MLPLearnerConfig
    model_class = MLPModel
