"""Networks for PPO on the assistive envs: MLP actors (tanh-squashed Gaussian) and critics per group.

A network is described by an :class:`MLPConfig` (sizes and activation), so a checkpoint or archive
stores the config beside the weights and rebuilds the network without the training code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import NormalParamExtractor, TensorDictModule, TensorDictModuleBase
from torch import nn
from torchrl.modules import ProbabilisticActor, TanhNormal, ValueOperator

from learners.rl.mlp import ACTIVATIONS, MLPConfig, build_mlp, deterministic_action, safe_tanh, sample_tanh_normal

__all__ = [
    "ACTIVATIONS", "ActorCriticConfig", "MLPConfig", "SamplingPolicy", "actor_mlp", "build_mlp",
    "deterministic_action", "make_actor", "make_critic", "tanh_normal", "tanh_normal_actor",
]


@dataclass(frozen=True)
class ActorCriticConfig:
    """Sizes of one group's actor and critic."""

    obs_dim: int
    act_dim: int
    hidden: tuple[int, ...] = field(default=(64, 64))

    def actor(self) -> MLPConfig:
        return MLPConfig(self.obs_dim, 2 * self.act_dim, self.hidden)

    def critic(self) -> MLPConfig:
        return MLPConfig(self.obs_dim, 1, self.hidden)


def tanh_normal(module: TensorDictModuleBase, prefix: tuple[str, ...] = ()) -> ProbabilisticActor:
    """A stochastic actor over ``module``, which writes ``loc`` and ``scale`` (under ``prefix``, e.g. a
    group, when given): a TanhNormal on [-1, 1] that writes ``action`` and ``action_log_prob``."""
    def key(name: str) -> Any:
        return (*prefix, name) if prefix else name

    return ProbabilisticActor(
        module,
        in_keys=[key("loc"), key("scale")],
        out_keys=[key("action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
        log_prob_key=key("action_log_prob"),
    )


def tanh_normal_actor(net: nn.Module, in_keys: Sequence[Any], prefix: tuple[str, ...] = ()) -> ProbabilisticActor:
    """:func:`tanh_normal` over ``net``, which maps ``in_keys`` to (loc, scale)."""
    out_keys = [(*prefix, "loc"), (*prefix, "scale")] if prefix else ["loc", "scale"]
    return tanh_normal(TensorDictModule(net, in_keys=list(in_keys), out_keys=out_keys), prefix)


def make_actor(group: str, config: MLPConfig) -> ProbabilisticActor:
    """A stochastic MLP actor for ``group``: (group, observation) -> (group, action) in [-1, 1]."""
    return tanh_normal_actor(nn.Sequential(build_mlp(config), NormalParamExtractor()), [(group, "observation")], (group,))


def make_critic(group: str, config: MLPConfig) -> ValueOperator:
    """A state-value critic for ``group``: (group, observation) -> (group, state_value)."""
    return ValueOperator(build_mlp(config), in_keys=[(group, "observation")], out_keys=[(group, "state_value")])


def actor_mlp(actor: ProbabilisticActor) -> nn.Sequential:
    """The plain MLP inside an actor made by :func:`make_actor` (what an archive stores)."""
    return actor.module[0].module[0]


class SamplingPolicy(TensorDictModuleBase):
    """Both groups' actors in one plain module, for collectors: same parameters, same distribution.

    It writes ``(group, "action")`` and ``(group, "action_log_prob")`` as the ProbabilisticActors
    would (same TanhNormal, same log-probability: tested), without tensordict.nn's per-output
    bookkeeping and the distribution objects (together about 1 ms a call for two actors, most of
    the fixed cost of a collector step). ``deterministic=True`` plays :func:`deterministic_action`.
    """

    def __init__(self, actors: dict[str, ProbabilisticActor], deterministic: bool = False) -> None:
        super().__init__()
        self.groups = list(actors)
        self.mlps = nn.ModuleList([actor_mlp(actors[g]) for g in self.groups])
        self.extractor = NormalParamExtractor()
        self.deterministic = deterministic
        self.in_keys = [(g, "observation") for g in self.groups]
        self.out_keys = [(g, k) for g in self.groups for k in ("action", "action_log_prob")]

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        for group, mlp in zip(self.groups, self.mlps):
            loc, scale = self.extractor(mlp(tensordict.get((group, "observation"))))
            if self.deterministic:
                action = safe_tanh(loc)
                log_prob = torch.zeros(loc.shape[:-1])
            else:
                action, log_prob = sample_tanh_normal(loc, scale)
            tensordict.set((group, "action"), action)
            tensordict.set((group, "action_log_prob"), log_prob)
        return tensordict
