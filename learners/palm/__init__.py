"""PALM (Prediction-based Assistive Latent eMbedding), He et al., CoRL 2022, registered as ``palm``.

``modules`` (the encoder, decoder and PALM's robot model), ``losses`` (L_pred and PALM's training
objective as TorchRL loss modules), ``learner`` (its config and the learner), ``ablations`` (PALM
with one setting changed, registered as ``palm-no-pred``, ``palm-kl0``, ``palm-frozen-encoder`` and
``palm-gru6``); ``adapters`` (the ``algorithm2`` and ``online-offset`` adapters), whose mechanics
are ``adaptation`` (Algorithm 2: the protocol), ``prediction_steps`` (its gradient steps on L_pred)
and ``online`` (the online latent offset). The training loop is the shared :mod:`learners.trainer`.
"""

from learners.palm import adapters  # noqa: F401  (registers PALM's adapters)
from learners.palm.ablations import PALMGRU6, PALMKL0, PALMFrozenEncoder, PALMNoPred
from learners.palm.learner import PALMConfig, PALMLearner

__all__ = ["PALMConfig", "PALMFrozenEncoder", "PALMGRU6", "PALMKL0", "PALMLearner", "PALMNoPred"]
