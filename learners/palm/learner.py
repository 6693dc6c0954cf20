"""The ``palm`` learner: its config, and how it trains (the shared trainer with :class:`PALMLoss`),
loads and adapts (:mod:`learners.palm.adaptation`)."""

from __future__ import annotations

import dataclasses
from typing import Any

from learners.api import HumanPopulation, register_learner
from learners.palm.adaptation import (OPTIMIZERS, PARAMETERS, SCHEDULES, SELECTION_CRITERIA, STEP_RULES, adapt_encoder,
                                      chosen_config, select_adaptation)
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
    adapt_episodes: int = 25  #: episodes with the new human before adapting (the paper: 25); also each mini train / eval set
    adapt_lr: float = 1e-4  #: rate delta of the test-time steps (the paper: 1e-4); chosen anew when candidates are given
    adapt_steps: int = 5  #: batch schedule: step counts 1..this are tried on train humans, the chosen one taken (the paper: 1 to 5)
    adapt_lr_candidates: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)  #: rates tried on train humans (empty: keep adapt_lr and adapt_steps)
    adapt_optimizer: str = "sgd"  #: "sgd": theta <- theta - delta grad L_pred (Algorithm 2); "adam": a fresh Adam (the earlier default)
    adapt_schedule: str = "batch"  #: "batch": the steps after all the episodes (D.2); "per-episode": one step after each (Algorithm 2's loop)
    adapt_parameters: str = "encoder"  #: what the steps change: "encoder" (D.1's E_theta), "decoder" (Algorithm 1's D_theta) or "both"
    adapt_step_rule: str = "held-out"  #: step count chosen on the mini eval sets ("held-out") or lowest loss on the data fit ("fit")
    adapt_select_members: int = 2  #: train members the settings are chosen on
    adapt_select_by: str = "pred_loss"  #: how the settings are chosen: "pred_loss" (the paper's, lowest L_pred) or "return" (highest return, not adapting a candidate)
    adapt_accept: bool = False  #: keep an adapted encoder only if it does not lower the return with that human (reads the reward at test time)
    adapt_anchor_coeff: float = 0.0  #: weight of the latent mean's squared drift from the unadapted encoder's during adaptation (0: the paper's loss)

    def __post_init__(self) -> None:
        for name, allowed in (("adapt_select_by", SELECTION_CRITERIA), ("adapt_optimizer", OPTIMIZERS),
                              ("adapt_schedule", SCHEDULES), ("adapt_parameters", PARAMETERS), ("adapt_step_rule", STEP_RULES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name}: expected one of {allowed}, got {getattr(self, name)!r}")
        if not self.adapt_anchor_coeff >= 0:
            raise ValueError(f"adapt_anchor_coeff: expected a number >= 0, got {self.adapt_anchor_coeff!r}")
        if not (isinstance(self.adapt_steps, int) and self.adapt_steps >= 0):
            raise ValueError(f"adapt_steps: expected an int >= 0, got {self.adapt_steps!r}")
        if not (isinstance(self.adapt_episodes, int) and self.adapt_episodes >= 1):
            raise ValueError(f"adapt_episodes: expected an int >= 1, got {self.adapt_episodes!r}")
        if any(not lr >= 0 for lr in self.adapt_lr_candidates) or not self.adapt_lr >= 0:
            raise ValueError(f"adapt_lr / adapt_lr_candidates: expected rates >= 0, got {self.adapt_lr!r} / {self.adapt_lr_candidates!r}")


@register_learner
class PALMLearner(TrainedLearner):
    name = "palm"
    config_class = PALMConfig
    model_class = PALMModel
    loss_class = PALMLoss
    adapts = True

    def prepare_adaptation(self, policy: TrainedPolicy, population: HumanPopulation) -> dict[str, Any]:
        if not self.config.adapt_lr_candidates:
            return {"lr": self.config.adapt_lr, "steps": self.config.adapt_steps}
        choice = select_adaptation(policy, population, self.config)
        self.config = chosen_config(self.config, choice)
        return choice

    def adapt(self, policy: TrainedPolicy, population: HumanPopulation, member: Any) -> TrainedPolicy:
        return adapt_encoder(policy, population, member, self.config)
