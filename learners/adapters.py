"""The adapter interface and registry: how a frozen robot is adapted to a new person at test time.

A learner is its architecture and its training config, frozen in its run directory. An adapter is
a separate part with its own declared config (``config_class``, a dataclass of knobs) that turns a
frozen policy plus the train humans into an adapted policy, without touching the run:

- ``applies_to(policy)``: whether it can adapt this policy (Algorithm 2 needs PALM's prediction
  network; an evaluation plan skips the runs an adapter does not apply to);
- ``prepare(policy, train_humans, run)`` -> state: what it chooses or measures on train humans
  only (never the people it will meet), given the run's facts (``run``: its seed and frozen config);
- ``adapt(policy, state, person)`` -> policy: a new policy for one person; the frozen one is left as
  it was;
- ``record(state)``: the JSON the evaluation stores beside the adapted rows.

Two kinds (``kind``):

- ``"between"``: adapts to one person from episodes played with them before it is scored (the
  paper's Algorithm 2); the evaluation adapts to each test person and scores the adapted policy with
  them, beside the frozen policy on the same people (``<learner>+<label>`` and
  ``<learner>@<same_label>`` rows);
- ``"within"``: the policy adapts as it plays (``adapt`` gets ``person=None``: it meets each person
  in the rollout); the evaluation plays its ``interactions`` consecutive episodes with every member
  of both splits and reads the episodes after the first, beside the frozen policy on the same
  episodes.

An evaluation runs at most one adapter of each kind (their results have one place each in an
evaluation's record). Adapters are found by name: the built-in ones register when their learner
package is imported (``algorithm2`` and ``online-offset`` in :mod:`learners.palm.adapters`), those
of other packages through the entry-point group ``assistive_marl.adapters`` (``name =
"pkg.mod:Class"``).
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, ClassVar

from learners.api import HumanPopulation, RobotPolicy, list_learners
from learners.rl.knobs import check_knobs, typed_overrides
from learners.rl.registry import Registry

__all__ = ["ADAPTER_ENTRY_POINT_GROUP", "KINDS", "Adapter", "AdapterConfig", "RunFacts", "get_adapter", "list_adapters",
           "make_adapter", "register_adapter"]

ADAPTER_ENTRY_POINT_GROUP = "assistive_marl.adapters"
KINDS = ("between", "within")  #: adapts before it is scored with a person / as it plays with them


@dataclass
class AdapterConfig:
    """Settings every adapter has (none yet); subclasses declare theirs as knobs."""

    def __post_init__(self) -> None:  # out-of-range values refused when the config is made
        check_knobs(self)


@dataclass(frozen=True)
class RunFacts:
    """What an adapter may read of the frozen run it adapts."""

    seed: int  #: the run's training seed: adaptations are seeded from it
    config: Any  #: the run's frozen learner config (read only)


class Adapter(abc.ABC):
    """Base of all adapters; subclasses set ``name``, ``label``, ``same_label``, ``kind`` and ``config_class``."""

    name: ClassVar[str] = ""  #: registry name (``--adapter NAME``)
    label: ClassVar[str] = ""  #: table rows of the adapted policy: ``<learner>+<label>``
    same_label: ClassVar[str] = ""  #: table rows of the frozen policy on the same people: ``<learner>@<same_label>``
    kind: ClassVar[str] = "between"  #: one of :data:`KINDS`
    config_class: ClassVar[type[AdapterConfig]] = AdapterConfig

    def __init__(self, config: AdapterConfig | None = None) -> None:
        config = config if config is not None else self.config_class()
        if not isinstance(config, self.config_class):
            raise ValueError(f"adapter {self.name!r}: expected a {self.config_class.__name__}, got {type(config).__name__}")
        self.config = config

    @abc.abstractmethod
    def applies_to(self, policy: RobotPolicy) -> bool:
        """Whether this adapter can adapt ``policy``."""

    @abc.abstractmethod
    def prepare(self, policy: RobotPolicy, train_humans: HumanPopulation, run: RunFacts) -> dict[str, Any]:
        """What the adaptation needs, chosen or measured on ``train_humans``' train split only."""

    @abc.abstractmethod
    def adapt(self, policy: RobotPolicy, state: dict[str, Any], person: Any) -> RobotPolicy:
        """A policy adapted to ``person`` (a population member; None for a ``"within"`` adapter)."""

    def record(self, state: dict[str, Any]) -> dict[str, Any]:
        """The JSON of ``state`` the evaluation stores (by default the state itself)."""
        return state


_ADAPTERS: Registry[type[Adapter]] = Registry("adapter", Adapter, ADAPTER_ENTRY_POINT_GROUP,
                                            list_learners)  # the learner packages register their adapters when imported


def register_adapter(cls: type[Adapter]) -> type[Adapter]:
    """Class decorator: register an adapter under ``cls.name`` (its labels and kind checked)."""
    if not (cls.name and cls.label and cls.same_label):
        raise ValueError(f"{cls.__name__}: an adapter needs a non-empty name, label and same_label")
    if cls.kind not in KINDS:
        raise ValueError(f"adapter {cls.name!r}: kind expected one of {KINDS}, got {cls.kind!r}")
    return _ADAPTERS.register(cls)


def list_adapters() -> list[str]:
    """Names of the built-in adapters and of those that installed packages declare."""
    return _ADAPTERS.names()


def get_adapter(name: str) -> type[Adapter]:
    """The adapter class registered (or declared by an entry point) as ``name``."""
    return _ADAPTERS.get(name)


def make_adapter(name: str, overrides: dict[str, Any] | None = None) -> Adapter:
    """Adapter ``name`` with its config's ``overrides`` (unknown keys and wrong types refused by name)."""
    cls = get_adapter(name)
    return cls(cls.config_class(**typed_overrides(cls.config_class, dict(overrides or {}), f"adapter {name!r}")))
