"""The learner interface and registry: how PALM, its baselines and third-party learners plug in.

A learner has a ``name`` and a typed config dataclass (``config_class``). ``train`` fits a robot
policy against humans sampled from a population's train split and leaves a run directory;
``load`` rebuilds the trained policy from that directory alone (the checkpoint carries the network
config). Adapting a trained policy to a new person is not the learner's: it is an adapter's
(:mod:`learners.adapters`), with a config of its own, so a loaded run's config is never changed.

A :class:`RobotPolicy` acts for B scenes at once from the robot's observations, keeping its own
history per scene: ``reset(B)`` starts B episodes, ``act`` gives actions, ``observe`` tells it what
both agents did, ``latent`` shows its current latent (None for policies without one). A policy that
needs privileged access to the scenes (the references: each member's expert, a scripted robot)
defines ``attach(env)``, which the rollout calls before the first step.

Learners are found by name: the built-in ones are the subpackages of ``learners`` other than
``rl`` (each registers its classes with :func:`register_learner` when imported, so adding a
learner is adding a folder), and those of other packages come through the entry-point group
``assistive_marl.learners`` (``name = "pkg.mod:Class"``), so a third party adds a learner without
editing this package.
"""

from __future__ import annotations

import abc
import dataclasses
import importlib
import json
import logging
import os
import pkgutil
from typing import Any, Callable, ClassVar, Iterable, Protocol, runtime_checkable

import numpy as np

from assistive_marl.files import write_json_atomic
from learners.rl.knobs import check_knobs, knob, typed_overrides
from learners.rl.registry import Registry

__all__ = [
    "ENTRY_POINT_GROUP", "HumanPopulation", "Learner", "LearnerConfig", "RobotPolicy", "get_learner", "list_learners",
    "load_policy", "make_config", "other_run_path", "read_run_info", "register_learner", "write_run_info",
]

ENTRY_POINT_GROUP = "assistive_marl.learners"
logger = logging.getLogger(__name__)
RUN_INFO = "learner.json"


@runtime_checkable
class RobotPolicy(Protocol):
    """What a learner returns: acts for B scenes at once, keeping its own history per scene."""

    def reset(self, num_envs: int) -> None:
        """Forget all history; the next ``act`` starts ``num_envs`` new episodes."""

    def act(self, observation: np.ndarray) -> np.ndarray:
        """Actions [B, act] in [-1, 1] from robot observations [B, obs]."""

    def observe(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        """What both agents did at the step just taken ([B, act_H], [B, act_R])."""

    def latent(self) -> np.ndarray | None:
        """The latent of the last ``act`` [B, latent], or None for a policy without one."""


class HumanPopulation(Protocol):
    """What learners need of a population (``populations.archive.Population`` is one)."""

    env_id: str
    spec: Any  #: its ``env_kwargs`` go to every scene

    def members(self, split: str | None = None) -> list[Any]:
        """The members of a split ("train" or "test"), or all; each has a ``condition`` dict."""

    def human(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        """The member's frozen human: observations [N, obs] -> actions [N, act]."""

    def expert(self, member: Any) -> Callable[[np.ndarray], np.ndarray]:
        """The member's co-optimized robot, which observes the task."""


@dataclasses.dataclass
class LearnerConfig:
    """Settings every learner has."""

    seed: int = knob(0, low=0)  #: seeds the learner's networks, sampling of humans and environments

    def __post_init__(self) -> None:  # every learner's config: out-of-range values refused when it is made
        check_knobs(self)


class Learner(abc.ABC):
    """Base of all learners; subclasses set ``name`` and ``config_class``."""

    name: ClassVar[str] = ""
    config_class: ClassVar[type[LearnerConfig]] = LearnerConfig
    #: trains only with the humans of several population draws (a PopulationUnion, own draw first):
    #: a preset trains it as a ``partner_draws`` row, and "every learner" leaves it out
    needs_partners: ClassVar[bool] = False
    #: reads at deployment what a deployed robot never sees (the scene's true task): a bound, not a robot;
    #: its tables' rows are kind "bound", left out of the learners' differences and headroom
    privileged: ClassVar[bool] = False

    def __init__(self, config: LearnerConfig | None = None) -> None:
        config = config if config is not None else self.config_class()
        if not isinstance(config, self.config_class):
            raise ValueError(f"learner {self.name!r}: expected a {self.config_class.__name__}, got {type(config).__name__}")
        self.config = config

    @abc.abstractmethod
    def train(self, population: HumanPopulation, run_dir: str) -> RobotPolicy:
        """Train against humans sampled from ``population``'s train split; everything goes in ``run_dir``."""

    @classmethod
    def load(cls, run_dir: str) -> RobotPolicy:
        """The trained policy of ``run_dir``, rebuilt from its files alone."""
        raise NotImplementedError(f"learner {cls.name!r} does not implement load")

    @classmethod
    def env_refusal(cls, env_id: str) -> str | None:
        """Why this learner cannot train on ``env_id``'s people (its ``train`` refuses them), or None where it can:
        most learners run on every env."""
        return None


_discovered = False


def _discover_builtins() -> None:
    """Import every learner folder of this package once (each registers its learners)."""
    global _discovered
    if _discovered:
        return
    _discovered = True
    package = __name__.rsplit(".", 1)[0]
    for info in pkgutil.iter_modules([os.path.dirname(__file__)]):
        if info.ispkg and info.name != "rl":
            importlib.import_module(f"{package}.{info.name}")


_LEARNERS: Registry[type[Learner]] = Registry("learner", Learner, ENTRY_POINT_GROUP, _discover_builtins)


def register_learner(cls: type[Learner]) -> type[Learner]:
    """Class decorator: register a learner under ``cls.name``."""
    return _LEARNERS.register(cls)


def list_learners() -> list[str]:
    """Names of the built-in learners and of those that installed packages declare."""
    return _LEARNERS.names()


def get_learner(name: str) -> type[Learner]:
    """The learner class registered (or declared by an entry point) as ``name``."""
    return _LEARNERS.get(name)


def make_config(name: str, overrides: dict[str, Any] | None = None) -> LearnerConfig:
    """The learner's config with ``overrides`` (unknown keys and wrong types are refused by name)."""
    cls = get_learner(name).config_class
    return cls(**typed_overrides(cls, dict(overrides or {}), f"learner {name!r}"))


def other_run_path(learner: Learner, knob: str, run_dir: str) -> str:
    """The run a path knob of ``learner``'s config names (``{seed}``: the config's seed; relative to ``run_dir``)."""
    template = getattr(learner.config, knob)
    try:
        return os.path.normpath(os.path.join(run_dir, template.format(seed=learner.config.seed)))  # an absolute one stays
    except (KeyError, IndexError, ValueError) as error:
        raise ValueError(f"learner {learner.name!r}: {knob} {template!r}: expected a path whose only field is {{seed}} "
                         f"({error!r})") from None


def write_run_info(run_dir: str, learner: Learner) -> None:
    """``learner.json`` in ``run_dir``: the learner's name and config, which ``load_policy`` reads."""
    os.makedirs(run_dir, exist_ok=True)
    write_json_atomic(os.path.join(run_dir, RUN_INFO), {"learner": learner.name, "config": dataclasses.asdict(learner.config)})


#: a retired knob whose stored value never changed training: read as absent whatever it is (PALM's
#: test-time adaptation settings, the ``algorithm2`` and ``online-offset`` adapters' own now)
MOVED_TO_ADAPTERS = object()

#: knobs a learner's config no longer has, with the value every run written before had: a stored config
#: that holds exactly that value reads as if the knob were not there (any other value is refused)
RETIRED_KNOBS: dict[str, Any] = {
    "interactions": 1,  # TrainerConfig's; now declared by the learners with memory across episodes (LILI, RILI)
    **dict.fromkeys(("adapt_episodes", "adapt_lr", "adapt_steps", "adapt_lr_candidates", "adapt_optimizer", "adapt_schedule",
                     "adapt_parameters", "adapt_step_rule", "adapt_select_members", "adapt_select_by", "adapt_accept",
                     "adapt_anchor_coeff", "adapt_online", "online_episodes", "online_prior_weight", "online_lr",
                     "online_steps"), MOVED_TO_ADAPTERS),
}


def _without_retired(name: str, config: dict[str, Any]) -> dict[str, Any]:
    fields = {f.name for f in dataclasses.fields(get_learner(name).config_class)}
    retired = {k for k, v in config.items() if k not in fields and k in RETIRED_KNOBS
               and RETIRED_KNOBS[k] in (v, MOVED_TO_ADAPTERS)}
    moved = sorted(k for k in retired if RETIRED_KNOBS[k] is MOVED_TO_ADAPTERS)
    if moved:
        logger.info("learner %r: the stored config's adaptation settings %s are the adapters' now (eval --adapter NAME "
                    "--set NAME.KEY=VALUE); not read", name, moved)
    return {k: v for k, v in config.items() if k not in retired}


def read_run_info(run_dir: str) -> tuple[Learner, dict[str, Any]]:
    """The learner (with its config) that wrote ``run_dir``, and the raw info; a clear error otherwise."""
    path = os.path.join(run_dir, RUN_INFO)
    if not os.path.isfile(path):
        raise ValueError(f"{run_dir}: not a training run (no {RUN_INFO}); expected a directory written by 'train'")
    try:
        with open(path, encoding="utf-8") as handle:
            info = json.load(handle)
        name, config = info["learner"], info["config"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path}: unreadable run info ({err}); expected {{'learner': name, 'config': {{...}}}}") from None
    return get_learner(name)(make_config(name, _without_retired(name, config))), info


def matching_run(source: str, *, who: str, role: str, name: str, config: Any, knobs: Iterable[str],
                 expected: str = "") -> Learner:
    """The learner of the run in ``source``, refused (naming ``who``, the knob ``role`` that named it, and each
    differing knob's two values) unless it is a ``name`` run whose ``knobs`` equal ``config``'s: a copied part of
    another run is only what this run would have trained if those knobs agree. ``expected`` ends the error."""
    other, _ = read_run_info(source)  # refuses a folder that is not a run
    differ = sorted(k for k in knobs if getattr(other.config, k, None) != getattr(config, k, None))
    if other.name != name or differ:
        values = ", ".join(f"{k}={getattr(other.config, k, None)!r}, here {getattr(config, k, None)!r}" for k in differ)
        raise ValueError(f"{who}: {role} {source!r} holds a {other.name!r} run"
                         + (f" with other knobs ({values})" if differ else "") + f"; expected a finished {name!r} run{expected}")
    return other


def load_policy(run_dir: str) -> RobotPolicy:
    """The trained policy of any learner's run directory."""
    learner, _ = read_run_info(run_dir)
    return type(learner).load(run_dir)

