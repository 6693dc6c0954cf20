"""The ``palm`` learner: its config, and how it trains (the shared trainer with :class:`PALMLoss`).
Its test-time adaptations are adapters of their own (:mod:`learners.palm.adapters`)."""

from __future__ import annotations

import dataclasses

from learners.api import register_learner
from learners.rl.knobs import knob
from learners.palm.losses import PALMLoss
from learners.palm.modules import PALMArch, PALMModel
from learners.trainer import TrainedLearner, TrainerConfig

__all__ = ["PALMConfig", "PALMLearner"]


@dataclasses.dataclass
class PALMConfig(PALMArch, TrainerConfig):
    """PALM's settings: its networks' sizes (:class:`~learners.palm.modules.PALMArch`), the trainer's and
    PPO's knobs, and L_pred's weights."""

    lambda_pred: float = knob(0.1, low=0)  #: weight of the prediction loss L_pred (the paper: 0.1)
    kl_coeff: float = knob(0.1, low=0)  #: c_KL, weight of the KL in L_pred


@register_learner
class PALMLearner(TrainedLearner):
    name = "palm"
    config_class = PALMConfig
    model_class = PALMModel
    loss_class = PALMLoss
