"""A trained learner's networks: the sizes read off the env, the actor (a learner's feature module,
then an MLP head) and the detached critic, wrapped as TorchRL's actor and value operator.

A learner subclasses :class:`RobotModel`, builds its feature module and calls ``_finish``; the
shared trainer (:mod:`learners.trainer`) trains it and :mod:`learners.policy` acts with it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from assistive_marl.extras import missing_extra

try:
    import torch
    from tensordict.nn import NormalParamExtractor
    from torch import nn
    from torchrl.modules import ValueOperator
except ModuleNotFoundError as err:  # the env library alone was installed
    raise missing_extra(err, "learners (the shared trainer)") from err

from learners.rl.mlp import MLPConfig, build_mlp
from learners.rl.networks import tanh_normal_actor
from learners.rl.shared_passes import shared

__all__ = ["DetachedCritic", "FeatureActor", "RobotDims", "RobotModel", "count_parameters", "with_dims"]


@dataclasses.dataclass
class RobotDims:
    """Sizes a robot model is built for, read off the env."""

    obs_dim: int  #: robot observation size (without the task)
    human_act_dim: int  #: human action size (history entries, PALM's decoder output)
    robot_act_dim: int  #: robot action size
    task_dim: int = 0  #: size of the privileged task vector
    members: int = 0  #: train members the learner meets (for one-hot member ids)

    @property
    def entry_dim(self) -> int:
        """Size of one history entry (o, a^H, a^R)."""
        return self.obs_dim + self.human_act_dim + self.robot_act_dim


def with_dims(arch: type) -> type:
    """The net config of a learner's architecture dataclass ``arch``: the env's sizes (RobotDims' fields,
    first), then ``arch``'s fields. A model is built from one, and every checkpoint stores it, so a run
    loads alone; the learner's config inherits ``arch``, so each architecture knob is declared once."""
    name = arch.__name__.removesuffix("Arch") + "NetConfig"
    net = dataclasses.make_dataclass(name, [], bases=(arch, RobotDims), namespace={"__module__": arch.__module__})
    net.__doc__ = f"The env's sizes and {arch.__name__}'s fields."
    return net


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


class FeatureActor(nn.Module):
    """(inputs) -> (loc, scale): a learner's feature module, then a two-hidden-layer tanh MLP head."""

    def __init__(self, features: nn.Module, feature_dim: int, hidden: int, act_dim: int) -> None:
        super().__init__()
        self.features = features
        self.body = build_mlp(MLPConfig(feature_dim, 2 * act_dim, (hidden, hidden)))
        self.extract = NormalParamExtractor()

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.head(shared(self.features, *inputs))

    def head(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(loc, scale) from given features (what adapting the latent online acts through)."""
        return self.extract(self.body(features))


class DetachedCritic(nn.Module):
    """State value from the actor's features, detached: only the actor's loss (and a learner's own
    terms) shape the features."""

    def __init__(self, actor: FeatureActor, hidden: int) -> None:
        super().__init__()
        self.actor = [actor]  # a reference, not a submodule: the critic owns no feature weights
        self.body = build_mlp(MLPConfig(actor.body[0].in_features, 1, (hidden, hidden)))

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            features = shared(self.actor[0].features, *inputs)
        return self.body(features)


class RobotModel(nn.Module):
    """A trained learner's networks. Subclasses name their architecture dataclass (``arch_class``, which
    the learner's config inherits), build ``actor_net`` (a :class:`FeatureActor`) from a net config
    (``with_dims(arch_class)``: the env's sizes and the architecture) and may override ``latent``; this
    base wraps the actor as TorchRL's actor and critic."""

    arch_class: ClassVar[type]  #: the learner's architecture knobs (a dataclass its config inherits)
    net_config_class: ClassVar[type]  #: ``with_dims(arch_class)`` unless a subclass sets it (saved in every checkpoint)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "arch_class" in cls.__dict__ and "net_config_class" not in cls.__dict__:
            cls.net_config_class = with_dims(cls.arch_class)

    def __init__(self, net_config: Any, window: int, memory: int = 0) -> None:
        super().__init__()
        self.net_config, self.window = net_config, window  #: window: history steps read (0: none)
        self.memory = memory  #: past interactions read (0: none; ``net_config.memory_steps`` steps each)

    @property
    def in_keys(self) -> list[str]:
        return ["history"] * bool(self.window) + ["memory"] * bool(self.memory) + ["observation"]

    def _finish(self, actor_net: FeatureActor, critic_hidden: int) -> None:
        """Wrap ``actor_net`` as the ProbabilisticActor (TanhNormal on [-1, 1]) and add the critic."""
        self.actor_net = actor_net
        self.actor = tanh_normal_actor(actor_net, self.in_keys)
        self.critic = ValueOperator(DetachedCritic(actor_net, critic_hidden), in_keys=self.in_keys)

    def latent(self, *inputs: torch.Tensor) -> torch.Tensor | None:
        """The latent the policy acts on, for the inputs of one step; None without one."""
        return None

    def privileged_inputs(self, privileged: dict[str, np.ndarray]) -> tuple[torch.Tensor, ...]:
        """Training-time inputs beyond (history, observation), from the env's privileged infos, in the
        order of ``in_keys`` after them (a model whose ``in_keys`` list more keys must override this)."""
        raise NotImplementedError(f"{type(self).__name__} reads {self.in_keys} but defines no privileged_inputs")

    def checkpoint_modules(self) -> dict[str, nn.Module]:
        """What a checkpoint stores (and ``load`` restores)."""
        return {"actor": self.actor, "critic": self.critic}
