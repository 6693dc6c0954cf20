"""The ``palm`` learner: its config, and how it trains (the shared trainer with :class:`PALMLoss`),
loads and adapts (:mod:`learners.palm.adaptation`)."""

from __future__ import annotations

import dataclasses
from typing import Any

from learners.api import HumanPopulation, register_learner
from learners.palm.adaptation import SELECTION_CRITERIA, adapt_encoder, select_adaptation_lr
from learners.palm.losses import PALMLoss
from learners.palm.modules import PALMModel
from learners.trainer import TrainedLearner, TrainedPolicy, TrainerConfig

__all__ = ["PALMConfig", "PALMLearner"]


@dataclasses.dataclass
class PALMConfig(TrainerConfig):
    lambda_pred: float = 0.1  #: weight of the prediction loss L_pred (the paper: 0.1)
    kl_coeff: float = 0.1  #: c_KL, weight of the KL in L_pred
    window: int = 4  #: history steps the encoder reads (the paper: 4)
    latent_dim: int = 4  #: size of z (the paper: 4)
    encoder_hidden: int = 64  #: GRU hidden size
    encoder_layers: int = 1  #: GRU layers
    decoder_hidden: int = 12  #: hidden size of the 3-layer decoder (the paper: 12)
    policy_hidden: int = 100  #: policy and critic hidden size (the paper: 100)
    latent_policy_gradients: bool = True  #: whether the policy's loss trains the encoder too (False: L_pred alone)
    adapt_episodes: int = 25  #: episodes with the new human before adapting (the paper: 25)
    adapt_lr: float = 1e-4  #: learning rate of the encoder's test-time steps (the paper: 1e-4); chosen anew when candidates are given
    adapt_steps: int = 5  #: at most this many steps; the lowest-loss one is kept (the paper: 1 to 5)
    adapt_lr_candidates: tuple[float, ...] = (1e-4, 3e-4, 1e-3)  #: rates tried on train humans (empty: keep adapt_lr)
    adapt_select_members: int = 2  #: train members the rate is chosen on
    adapt_select_by: str = "pred_loss"  #: how the rate is chosen: "pred_loss" (the paper's, lowest L_pred) or "return" (highest return, 0 = no adaptation a candidate)
    adapt_accept: bool = False  #: keep an adapted encoder only if it does not lower the return with that human (reads the reward at test time)
    adapt_anchor_coeff: float = 0.0  #: weight of the latent mean's squared drift from the unadapted encoder's during adaptation (0: the paper's loss)

    def __post_init__(self) -> None:
        if self.adapt_select_by not in SELECTION_CRITERIA:
            raise ValueError(f"adapt_select_by: expected one of {SELECTION_CRITERIA}, got {self.adapt_select_by!r}")
        if not self.adapt_anchor_coeff >= 0:
            raise ValueError(f"adapt_anchor_coeff: expected a number >= 0, got {self.adapt_anchor_coeff!r}")


@register_learner
class PALMLearner(TrainedLearner):
    name = "palm"
    config_class = PALMConfig
    model_class = PALMModel
    loss_class = PALMLoss
    adapts = True

    def prepare_adaptation(self, policy: TrainedPolicy, population: HumanPopulation) -> dict[str, Any]:
        if not self.config.adapt_lr_candidates:
            return {"lr": self.config.adapt_lr}
        choice = select_adaptation_lr(policy, population, self.config)
        self.config = dataclasses.replace(self.config, adapt_lr=choice["lr"])
        return choice

    def adapt(self, policy: TrainedPolicy, population: HumanPopulation, member: Any) -> TrainedPolicy:
        return adapt_encoder(policy, population, member, self.config)
