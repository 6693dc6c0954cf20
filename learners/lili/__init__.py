"""The ``lili`` learner: Learning Latent Representations to Influence multi-agent interaction (Xie et
al. 2020), the paper's LILI baseline, mapped to PALM's setting.

An interaction is an episode with one human; the robot meets each training human for ``interactions``
consecutive episodes (:class:`~learners.frozen.FrozenHumanVectorEnv` ``episodes_per_member``) and
remembers the last one (:class:`~learners.interactions.InteractionMemory`: ``memory_steps`` evenly
spaced steps of (o, a^H, a^R, r)). A deterministic strategy encoder (MLP ``encoder_hidden`` x 2, no
KL) maps the previous interaction to z in R^``latent_dim`` (zero at a first meeting); a decoder
predicts, from (o_t, a^R_t, z), the reward r_t and the next observation o_{t+1} of the current
interaction (LILI's: the latent of the last interaction predicts how this one goes). The policy
acts on (o_t, z); the critic reads the same, detached. PPO + BC replaces LILI's SAC, as for every
learner here; ``loss_lili`` = lambda_pred times the decoder's mean squared error, gradients reaching
the encoder through z. ``latent()`` is z. Evaluation meets each human ``interactions`` times and
scores the mean, first meeting included.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torch import nn

from learners.api import register_learner
from learners.interactions import StrategyEncoder, memory_entry_dim
from learners.objectives import PPOBCLoss
from learners.rl.mlp import MLPConfig, build_mlp
from learners.rl.knobs import knob
from learners.model import FeatureActor, RobotModel, with_dims
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["LILIArch", "LILIConfig", "LILILoss", "LILIModel", "LILINetConfig"]


@dataclasses.dataclass
class LILIArch:
    interactions: int = knob(3, low=1)  #: consecutive episodes with each human, in training and evaluation
    memory_steps: int = knob(10, low=1)  #: evenly spaced steps kept of the last interaction
    latent_dim: int = knob(8, low=1)  #: size of z (LILI's)
    encoder_hidden: int = knob(128, low=1)  #: hidden size of the strategy encoder and the decoder (LILI's 128-128)
    policy_hidden: int = knob(100, low=1)  #: policy and critic hidden size (PALM's)
    memory_interactions: ClassVar[int] = 1  #: interactions remembered: the last one (LILI's; not a knob)


@dataclasses.dataclass
class LILIConfig(LILIArch, TrainerConfig):
    lambda_pred: float = knob(0.1, low=0)  #: weight of the decoder's loss (PALM's lambda_pred)


LILINetConfig = with_dims(LILIArch)


class LILIFeatures(nn.Module):
    def __init__(self, encoder: StrategyEncoder) -> None:
        super().__init__()
        self.encoder = encoder

    def forward(self, memory: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        return torch.cat((observation, self.encoder(memory[:, -1])), dim=-1)


class LILIModel(RobotModel):
    arch_class = LILIArch
    in_keys = ("memory", "observation")

    def __init__(self, config: LILINetConfig) -> None:
        super().__init__(config)
        h = config.encoder_hidden
        entry = memory_entry_dim(config.obs_dim, config.human_act_dim, config.robot_act_dim)
        self.encoder = StrategyEncoder(config.memory_steps, entry, (h, h), config.latent_dim)
        self.decoder = build_mlp(MLPConfig(config.obs_dim + config.robot_act_dim + config.latent_dim, 1 + config.obs_dim, (h, h)))
        self._finish(FeatureActor(LILIFeatures(self.encoder), config.obs_dim + config.latent_dim, config.policy_hidden,
                                  config.robot_act_dim), config.policy_hidden)

    def latent(self, memory: torch.Tensor, observation: torch.Tensor) -> torch.Tensor:
        return self.encoder(memory[:, -1])

    def checkpoint_modules(self) -> dict[str, nn.Module]:
        return {**super().checkpoint_modules(), "decoder": self.decoder}


class LILILoss(PPOBCLoss):
    """PPO + BC, and ``loss_lili`` = lambda_pred * MSE of the decoder's (r_t, o_{t+1}) from
    (o_t, a^R_t, z); ``reward_error`` is the reward part alone (unweighted)."""

    @dataclasses.dataclass
    class _AcceptedKeys(PPOBCLoss._AcceptedKeys):
        reward: NestedKey = "reward"  #: r_t, the decoder's first target
        next_observation: NestedKey = "next_observation"  #: o_{t+1}, the rest of its target

    default_keys = _AcceptedKeys
    loss_keys = ("loss_ppo", "loss_bc", "loss_lili")

    def __init__(self, model: Any, config: Any) -> None:
        super().__init__(model, config)
        self.encoder, self.decoder = model.encoder, model.decoder
        self.lambda_pred = config.lambda_pred

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        out = super().forward(tensordict)
        keys = self.tensor_keys
        z = self.encoder(tensordict.get("memory")[:, -1])  # the model's inputs, under its in_keys
        observation, action = tensordict.get("observation"), tensordict.get(keys.action)
        prediction = self.decoder(torch.cat((observation, action, z), dim=-1))
        target = torch.cat((tensordict.get(keys.reward).reshape(-1, 1), tensordict.get(keys.next_observation)), dim=-1)
        squared = (prediction - target).pow(2)
        out.set("loss_lili", self.lambda_pred * squared.mean())
        out.set("reward_error", squared[:, 0].mean().detach())
        return out


@register_learner
class LILILearner(TrainedLearner):
    name = "lili"
    config_class = LILIConfig
    model_class = LILIModel
    loss_class = LILILoss
