"""PALM (Prediction-based Assistive Latent eMbedding), He et al., CoRL 2022: its parts.

Built so far: the history window (``history``), the encoder / decoder / latent-conditioned policy
networks (``modules``) and the losses as TorchRL-style modules (``losses``). The training loop,
test-time adaptation and the learner registered as ``palm`` follow (issue 4).
"""
