"""PPO's hyper-parameters, declared once (torch-free, so that a population spec can embed them
without importing torch); the algorithm is :mod:`learners.rl.ppo`."""

from __future__ import annotations

from dataclasses import dataclass, fields

from learners.rl.knobs import check_knobs, knob

__all__ = ["PPOConfig"]


@dataclass
class PPOConfig:
    """PPO's knobs, declared once: the robot trainer's config and the co-optimization budget are
    PPOConfigs with their own defaults (:func:`~learners.rl.knobs.knob_defaults`) and their loops' knobs."""

    lr: float = knob(3e-4, low=0, low_open=True)  #: Adam learning rate
    gamma: float = knob(0.99, low=0, high=1)  #: discount factor
    lmbda: float = knob(0.95, low=0, high=1)  #: GAE's lambda
    clip_epsilon: float = knob(0.2, low=0, low_open=True)  #: PPO's clip on the probability ratio
    epochs: int = knob(4, low=1)  #: passes over each collected batch
    entropy_coeff: float = knob(1e-3, low=0)  #: c_H, weight of the entropy bonus
    critic_coeff: float = knob(0.5, low=0)  #: c_V, weight of the value loss
    critic_loss: str = knob("smooth_l1", choices=("smooth_l1", "l2", "l1"))  #: value loss (TorchRL's names)
    max_grad_norm: float = knob(0.5, low=0, low_open=True)  #: gradient-norm clip of each step

    def __post_init__(self) -> None:
        check_knobs(self)

    def ppo(self) -> "PPOConfig":
        """The PPO knobs alone (of a config that embeds them)."""
        return PPOConfig(**{f.name: getattr(self, f.name) for f in fields(PPOConfig)})
