"""The env registry: ids to constructors, ``make`` and ``list_envs``.

A released id's behaviour is frozen; a change that alters it is registered under a new version.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from assistive_marl.core import AssistiveEnv

__all__ = ["EnvSpec", "register", "make", "list_envs", "spec"]


@dataclass(frozen=True)
class EnvSpec:
    """A registered env: what :func:`make` builds for an id."""

    id: str  #: the versioned id, e.g. ``"ItchScratching-v0"``
    #: "module:ClassName" of the ParallelEnv; imported on first use.
    entry_point: str
    summary: str  #: one line on what the env is

    def load(self) -> type[AssistiveEnv]:
        module, _, name = self.entry_point.partition(":")
        return getattr(importlib.import_module(module), name)


_REGISTRY: dict[str, EnvSpec] = {}


def register(env_id: str, entry_point: str, summary: str = "") -> None:
    if env_id in _REGISTRY:
        raise ValueError(f"env id {env_id!r} is already registered")
    _REGISTRY[env_id] = EnvSpec(env_id, entry_point, summary)


def spec(env_id: str) -> EnvSpec:
    try:
        return _REGISTRY[env_id]
    except KeyError:
        raise ValueError(f"unknown env id {env_id!r}: expected one of {list_envs()}") from None


def list_envs() -> list[str]:
    """Registered env ids, sorted."""
    return sorted(_REGISTRY)


def make(env_id: str, **kwargs: Any) -> AssistiveEnv:
    """A new PettingZoo ParallelEnv for ``env_id``; ``kwargs`` go to its constructor."""
    cls = spec(env_id).load()
    try:
        return cls(**kwargs)
    except TypeError as err:  # an unknown keyword: name it and what the env takes
        import inspect

        accepted = [
            name
            for klass in (cls, AssistiveEnv)
            for name, param in inspect.signature(klass.__init__).parameters.items()
            if name != "self" and param.kind is param.KEYWORD_ONLY
        ]
        raise ValueError(f"{env_id}: {err}; accepted arguments: {accepted}") from err


register(
    "AssistiveReacher-v0",
    "assistive_marl.envs.assistive_reacher_v0:AssistiveReacherEnv",
    "planar 2-link arm carries a human puck to a goal only the human knows",
)
register(
    "AssistiveReacher-v1",
    "assistive_marl.envs.assistive_reacher_v1:AssistiveReacherV1Env",
    "v0 with a compliant grip and hand: the human's push moves the held pair toward its goal",
)
register(
    "ItchScratching-v0",
    "assistive_marl.envs.itch_scratching_v0:ItchScratchingEnv",
    "7-DoF iiwa with a scratcher scratches an itch on a seated human's right arm",
)
register(
    "BedBathing-v0",
    "assistive_marl.envs.bed_bathing_v0:BedBathingEnv",
    "7-DoF iiwa with a washcloth washes a patch on a lying human's forearm that only the human knows",
)
