"""A trained learner's networks: the sizes read off the env, the actor (a learner's feature module,
then an MLP head) and the detached critic, wrapped as TorchRL modules that read and write a TensorDict.

A learner subclasses :class:`RobotModel`, names its inputs (``in_keys``), builds its feature module
and calls ``_finish``; the shared trainer (:mod:`learners.trainer`) trains it and
:mod:`learners.policy` acts with it. On a TensorDict the model makes one feature pass
(``features_op``: the inputs to ``"features"``, and a learner's own intermediate outputs, e.g. PALM's
``"encoder_state"`` and ``"latent"``); the policy head (``head``: ``"features"`` to ``"loc"`` and
``"scale"``; ``policy_head``: the TanhNormal actor over it) and the critic (``"features"``, detached, to
``"state_value"``) read that pass, so a loss runs the feature module once per mini-batch.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from assistive_marl.extras import missing_extra

try:
    import torch
    from tensordict import TensorDictBase
    from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase
    from torch import nn
    from torchrl.modules import ProbabilisticActor, ValueOperator
except ModuleNotFoundError as err:  # the env library alone was installed
    raise missing_extra(err, "learners (the shared trainer)") from err

from learners.rl.mlp import MLPConfig, build_mlp
from learners.rl.networks import tanh_normal, tanh_normal_actor

__all__ = ["FEATURES", "DetachedCritic", "FeatureActor", "RobotDims", "RobotModel", "count_parameters", "with_dims"]

FEATURES = "features"  #: the TensorDict entry of a model's feature pass (what its policy head and critic read)


@dataclasses.dataclass
class RobotDims:
    """Sizes a robot model is built for, read off the env."""

    obs_dim: int  #: robot observation size (without the task)
    human_act_dim: int  #: human action size (history entries, PALM's decoder output)
    robot_act_dim: int  #: robot action size
    task_dim: int = 0  #: size of the privileged task vector
    members: int = 0  #: train members the learner meets (for one-hot member ids)
    runs: int = 0  #: co-optimization runs the train members come from (their human networks)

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

    @property
    def feature_dim(self) -> int:
        return self.body[0].in_features

    def forward(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.head(self.features(*inputs))

    def head(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(loc, scale) from given features (what the TensorDict path and adapting the latent online act through)."""
        return self.extract(self.body(features))


class DetachedCritic(nn.Module):
    """State value from the actor's features, detached: only the actor's loss (and a learner's own
    terms) shape the features."""

    def __init__(self, feature_dim: int, hidden: int) -> None:
        super().__init__()
        self.body = build_mlp(MLPConfig(feature_dim, 1, (hidden, hidden)))

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.body(features.detach())


INPUT_ORDER = ("history", "memory", "observation")  #: the inputs a policy keeps, in the order it passes them


def check_in_keys(in_keys: tuple[str, ...]) -> None:
    """A model's ``in_keys``: those of ``INPUT_ORDER`` it reads, in that order, ``"observation"`` among them,
    then its training-only inputs (the policy builds its inputs in this order, so another would mislabel them)."""
    known = [key for key in in_keys if key in INPUT_ORDER]
    extra = in_keys[len(known):]
    if "observation" not in known or known != [key for key in INPUT_ORDER if key in known] or any(k in INPUT_ORDER for k in extra):
        raise ValueError(f"in_keys {tuple(in_keys)}: expected {INPUT_ORDER}'s keys that the model reads, in that order and with "
                         "'observation', then its training-only inputs")


class RobotModel(nn.Module):
    """A trained learner's networks. Subclasses name their architecture dataclass (``arch_class``, which
    the learner's config inherits) and their inputs (``in_keys``), build ``actor_net`` (a
    :class:`FeatureActor`) from a net config (``with_dims(arch_class)``: the env's sizes and the
    architecture) and may override ``latent``; this base wraps the actor and the critic as TorchRL
    modules (see the module's docstring).

    The inputs a policy keeps for a model follow its ``in_keys``: ``"history"``, the last
    ``net_config.window`` steps (:class:`~learners.history.HistoryWindow`); ``"memory"``, the last
    ``net_config.memory_interactions`` episodes (:class:`~learners.interactions.InteractionMemory`);
    ``"observation"``, o_t. Any other key is an input of the training rollout alone, fixed for an
    episode, which the model makes from the training env at the episode's first step with a
    ``training_inputs(env)`` method of its own (RMA's privileged
    factors; PALM's sampled latent offsets); a deployed policy acts without them."""

    arch_class: ClassVar[type]  #: the learner's architecture knobs (a dataclass its config inherits)
    net_config_class: ClassVar[type]  #: ``with_dims(arch_class)`` unless a subclass sets it (saved in every checkpoint)
    in_keys: tuple[str, ...] = ("observation",)  #: the model's inputs, in the order its feature module takes them
    latent_name: ClassVar[str] = "z"  #: what ``play`` calls the latent it shows live
    latent_is_task: ClassVar[bool] = False  #: whether the latent estimates the task vector (``play`` then shows the true one beside it)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "arch_class" in cls.__dict__ and "net_config_class" not in cls.__dict__:
            cls.net_config_class = with_dims(cls.arch_class)

    def __init__(self, net_config: Any) -> None:
        super().__init__()
        self.net_config = net_config

    def _finish(self, actor_net: FeatureActor, critic_hidden: int, features_op: TensorDictModuleBase | None = None) -> None:
        """Wrap ``actor_net``: ``actor``, the ProbabilisticActor (TanhNormal on [-1, 1]) from the inputs
        (what checkpoints store); ``features_op``, the feature pass (``actor_net.features`` unless a
        learner writes more entries); ``head`` and ``policy_head``, the actor from ``"features"``; and
        ``critic``, the detached critic from ``"features"``."""
        check_in_keys(self.in_keys)
        self.actor_net = actor_net
        self.actor = tanh_normal_actor(actor_net, self.in_keys)
        self.features_op = features_op or TensorDictModule(actor_net.features, in_keys=list(self.in_keys), out_keys=[FEATURES])
        # the head's own parameters only (the features reach it through the TensorDict): ClipPPOLoss's actor owns no encoder
        self.head = TensorDictModule(nn.Sequential(actor_net.body, actor_net.extract), in_keys=[FEATURES], out_keys=["loc", "scale"])
        self.policy_head: ProbabilisticActor = tanh_normal(self.head)
        self.critic = ValueOperator(DetachedCritic(actor_net.feature_dim, critic_hidden), in_keys=[FEATURES])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The model's outputs on ``tensordict`` (its ``in_keys``), written into it: the feature pass's
        entries, ``loc`` and ``scale`` (the policy's Gaussian before the tanh), ``state_value`` and,
        for a model with one, ``latent``."""
        self.features_op(tensordict)
        self.head(tensordict)
        self.critic(tensordict)
        if "latent" not in self.features_op.out_keys and type(self).latent is not RobotModel.latent:
            tensordict.set("latent", self.latent(*(tensordict.get(key) for key in self.in_keys)))
        return tensordict

    def latent(self, *inputs: torch.Tensor) -> torch.Tensor | None:
        """The latent the deployed policy acts on (without training-time inputs such as PALM's latent
        offsets), for the inputs of one step; None without one."""
        return None

    def checkpoint_modules(self) -> dict[str, nn.Module]:
        """What a checkpoint stores (and ``load`` restores)."""
        return {"actor": self.actor, "critic": self.critic}
