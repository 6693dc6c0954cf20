"""PALM (Prediction-based Assistive Latent eMbedding), He et al., CoRL 2022: its parts.

The history window (``history``), the encoder / decoder networks (``modules``) and the losses as
TorchRL-style modules (``losses``). The policy built on them is in ``learners.robot_nets``, the
training loop in ``learners.robot_learning``, the learner and test-time adaptation in
``learners.builtin`` (registered as ``palm``).
"""
