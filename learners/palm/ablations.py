"""PALM's ablations (the paper's Table 2) as registered learners: PALM with one setting changed.

| name | what changes | the paper's reacher OOD |
|---|---|---|
| ``palm`` | nothing (with test-time optimization: the ``palm+adapt`` rows) | 0.43 +- 0.13 (with), 0.38 +- 0.10 (without) |
| ``palm-no-pred`` | lambda_pred = 0: no L_pred, the encoder learns from the policy's loss alone | 0.30 +- 0.05 |
| ``palm-kl0`` | c_KL = 0: L_pred without its KL | 0.32 +- 0.08 |
| ``palm-frozen-encoder`` | the policy's loss does not reach the encoder: L_pred alone trains it | 0.24 +- 0.04 |
| ``palm-gru6`` | the paper's "recurrent network with six layers": a 6-layer GRU encoder | (the paper's architecture as written) |

Each is a config subclass with other defaults, so ``make_config`` and ``--set`` work on them as on
``palm``, and their run directories load alone.
"""

from __future__ import annotations

import dataclasses

from learners.api import register_learner
from learners.rl.knobs import knob_defaults
from learners.palm.learner import PALMConfig, PALMLearner

__all__ = ["PALMFrozenEncoder", "PALMGRU6", "PALMKL0", "PALMNoPred"]


@dataclasses.dataclass
@knob_defaults(lambda_pred=0.0)
class PALMNoPredConfig(PALMConfig):
    """No prediction loss."""


@dataclasses.dataclass
@knob_defaults(kl_coeff=0.0)
class PALMKL0Config(PALMConfig):
    """L_pred without its KL term."""


@dataclasses.dataclass
@knob_defaults(latent_policy_gradients=False)
class PALMFrozenEncoderConfig(PALMConfig):
    """The encoder learns from L_pred only."""


@dataclasses.dataclass
@knob_defaults(encoder_layers=6)
class PALMGRU6Config(PALMConfig):
    """The paper's six-layer recurrent encoder."""


@register_learner
class PALMNoPred(PALMLearner):
    name = "palm-no-pred"
    config_class = PALMNoPredConfig


@register_learner
class PALMKL0(PALMLearner):
    name = "palm-kl0"
    config_class = PALMKL0Config


@register_learner
class PALMFrozenEncoder(PALMLearner):
    name = "palm-frozen-encoder"
    config_class = PALMFrozenEncoderConfig


@register_learner
class PALMGRU6(PALMLearner):
    name = "palm-gru6"
    config_class = PALMGRU6Config
