"""The learner interface and registry: how PALM, its baselines and third-party learners plug in.

A learner has a ``name``, a typed config dataclass (``config_class``), trains a robot policy against
humans sampled from a population's train split, and returns a :class:`RobotPolicy` that acts from
the robot's observation and its own history. It may adapt that policy to one new human from a
budget of episodes (PALM's test-time optimization); the default is to return it unchanged.

Learners are found by name: the built-ins registered with :func:`register_learner`, and those of
other packages through the entry-point group ``assistive_marl.learners`` (``name = "pkg.mod:Class"``
in the package's metadata), so a third party adds a learner without editing this package.
"""

from __future__ import annotations

import abc
import dataclasses
from importlib.metadata import entry_points
from typing import Any, Callable, ClassVar, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "ENTRY_POINT_GROUP", "Learner", "LearnerConfig", "RobotPolicy", "get_learner", "list_learners",
    "register_learner", "make_config",
]

ENTRY_POINT_GROUP = "assistive_marl.learners"


@runtime_checkable
class RobotPolicy(Protocol):
    """What a learner returns: acts for B scenes at once, keeping its own history per scene."""

    def reset(self, num_envs: int) -> None:
        """Forget all history; the next ``act`` starts B new episodes."""

    def act(self, observation: np.ndarray, done: np.ndarray | None = None) -> np.ndarray:
        """Actions [B, act] in [-1, 1] from robot observations [B, obs]; ``done`` [B] marks scenes
        whose previous step ended an episode (their history restarts)."""


@dataclasses.dataclass
class LearnerConfig:
    """Settings every learner has."""

    seed: int = 0  #: seeds the learner's networks, sampling of humans and environments


class Learner(abc.ABC):
    """Base of all learners; subclasses set ``name`` and ``config_class``."""

    name: ClassVar[str] = ""
    config_class: ClassVar[type[LearnerConfig]] = LearnerConfig

    def __init__(self, config: LearnerConfig | None = None) -> None:
        config = config if config is not None else self.config_class()
        if not isinstance(config, self.config_class):
            raise ValueError(f"learner {self.name!r}: expected a {self.config_class.__name__}, got {type(config).__name__}")
        self.config = config

    @abc.abstractmethod
    def train(self, population: Any, run_dir: str) -> RobotPolicy:
        """Train against humans sampled from ``population``'s train split; checkpoints go in ``run_dir``."""

    def adapt(self, policy: RobotPolicy, population: Any, member: Any) -> RobotPolicy:
        """Adapt ``policy`` to one new human (a population member) from a budget of episodes with it;
        by default, no change."""
        return policy


_BUILTINS: dict[str, type[Learner]] = {}


def register_learner(cls: type[Learner]) -> type[Learner]:
    """Class decorator: register a built-in learner under ``cls.name``."""
    if not cls.name:
        raise ValueError(f"{cls.__name__}: a learner needs a non-empty name")
    if cls.name in _BUILTINS and _BUILTINS[cls.name] is not cls:
        raise ValueError(f"a learner named {cls.name!r} is already registered")
    _BUILTINS[cls.name] = cls
    return cls


def _entry_point_learners() -> dict[str, Callable[[], type[Learner]]]:
    return {ep.name: ep.load for ep in entry_points(group=ENTRY_POINT_GROUP)}


def _load_builtins() -> None:
    import learners.builtin  # noqa: F401  (registers palm, rnn, mlp, oracle)


def list_learners() -> list[str]:
    """Names of the built-in learners and of those that installed packages declare."""
    _load_builtins()
    return sorted(set(_BUILTINS) | set(_entry_point_learners()))


def get_learner(name: str) -> type[Learner]:
    _load_builtins()
    if name in _BUILTINS:
        return _BUILTINS[name]
    plugins = _entry_point_learners()
    if name not in plugins:
        raise ValueError(f"unknown learner {name!r}: expected one of {list_learners()}")
    cls = plugins[name]()
    if not (isinstance(cls, type) and issubclass(cls, Learner)):
        raise ValueError(f"entry point {name!r} of group {ENTRY_POINT_GROUP!r} is not a Learner subclass: {cls!r}")
    return cls


def make_config(name: str, overrides: dict[str, Any] | None = None) -> LearnerConfig:
    """The learner's config with ``overrides`` (unknown keys and wrong types are refused by name)."""
    cls = get_learner(name).config_class
    fields = {f.name: f for f in dataclasses.fields(cls)}
    overrides = dict(overrides or {})
    for key, value in overrides.items():
        if key not in fields:
            raise ValueError(f"learner {name!r}: unknown config key {key!r}; expected {sorted(fields)}")
        default = getattr(cls(), key)
        if isinstance(default, bool) != isinstance(value, bool) or (
            isinstance(default, (int, float)) and not isinstance(value, (int, float))
        ):
            raise ValueError(f"learner {name!r}: config key {key!r} expected {type(default).__name__}, got {value!r}")
    return cls(**overrides)
