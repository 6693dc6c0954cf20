"""The ``mlp`` learner: no history, pi(o_t), the paper's MLP baseline (section D); PPO + BC by the
shared trainer."""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from learners.api import register_learner
from learners.rl.knobs import knob
from learners.model import FeatureActor, RobotModel, with_dims
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["MLPArch", "MLPLearner", "MLPLearnerConfig", "MLPModel", "MLPNetConfig"]


@dataclasses.dataclass
class MLPArch:
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)


@dataclasses.dataclass
class MLPLearnerConfig(MLPArch, TrainerConfig):
    pass


MLPNetConfig = with_dims(MLPArch)


class ObservationFeatures(nn.Module):
    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return observation


class MLPModel(RobotModel):
    arch_class = MLPArch

    def __init__(self, config: MLPNetConfig) -> None:
        super().__init__(config)
        self._finish(FeatureActor(ObservationFeatures(), config.obs_dim, config.policy_hidden, config.robot_act_dim), config.policy_hidden)


@register_learner
class MLPLearner(TrainedLearner):
    name = "mlp"
    config_class = MLPLearnerConfig
    model_class = MLPModel
