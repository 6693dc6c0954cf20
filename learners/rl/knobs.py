"""A config field's valid values, declared with the field, and the one check that reads them.

    iterations: int = knob(200, low=1)  #: training iterations
    lr: float = knob(3e-4, low=0, low_open=True)  #: learning rate
    critic_loss: str = knob("smooth_l1", choices=("smooth_l1", "l2", "l1"))  #: value loss

``check_knobs(config)`` (every :class:`~learners.api.LearnerConfig` runs it when it is made, so
``make_config``, ``--set`` and a run directory's stored config all pass through it) raises a
ValueError that names the field, what was expected and what it got, before any work starts. A
field declared without ``knob`` is not range-checked (its type still is, by ``make_config``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["Range", "check_knobs", "knob", "knob_defaults", "typed_overrides"]


@dataclass(frozen=True)
class Range:
    """The values a knob accepts: numbers in [low, high] (an end open when ``*_open``; ``integer`` for
    ints), or one of ``choices``; ``each``: the bounds apply to every item of a tuple value."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    integer: bool = False
    choices: tuple[Any, ...] | None = None
    each: bool = False

    def describe(self) -> str:
        if self.choices is not None:
            return f"one of {self.choices}"
        kind = "an int" if self.integer else "a number"
        bounds = []
        if self.low is not None:
            bounds.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            bounds.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        text = f"{kind} {' and '.join(bounds)}".strip()
        return f"a sequence of {text.replace('an int', 'ints').replace('a number', 'numbers')}" if self.each else text

    def accepts(self, value: Any) -> bool:
        if self.choices is not None:
            return value in self.choices
        if self.each:
            return isinstance(value, (tuple, list)) and all(Range(self.low, self.high, self.low_open, self.high_open,
                                                                   self.integer).accepts(v) for v in value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        if self.high is not None and (value >= self.high if self.high_open else value > self.high):
            return False
        return True


def knob(default: Any, **valid: Any) -> Any:
    """A dataclass field with ``default`` whose values must satisfy ``Range(**valid)``."""
    integer = valid.pop("integer", isinstance(default, int) and not isinstance(default, bool) and "choices" not in valid)
    return dataclasses.field(default=default, metadata={"range": Range(integer=integer, **valid)})


def knob_defaults(**defaults: Any) -> Callable[[type], type]:
    """A class decorator, placed under ``@dataclass``: the class inherits the named knobs of its base
    with other defaults (the declaration, its doc and its range stay the base's, so a knob is declared
    once however many configs embed it)::

        @dataclasses.dataclass
        @knob_defaults(max_grad_norm=1.0, epochs=10)
        class TrainerConfig(PPOConfig): ...
    """

    def decorate(cls: type) -> type:
        inherited = {f.name: f for base in cls.__mro__[1:] if dataclasses.is_dataclass(base) for f in dataclasses.fields(base)}
        unknown = sorted(set(defaults) - set(inherited))
        if unknown:
            raise TypeError(f"{cls.__name__}: knob_defaults for {unknown}, which no base declares")
        annotations = dict(cls.__dict__.get("__annotations__", {}))
        for name, value in defaults.items():
            if name in annotations:
                raise TypeError(f"{cls.__name__}.{name}: declared here and given a default by knob_defaults")
            annotations[name] = inherited[name].type
            setattr(cls, name, dataclasses.field(default=value, metadata=inherited[name].metadata))
        cls.__annotations__ = annotations
        return cls

    return decorate


def check_knobs(config: Any) -> None:
    """A ValueError naming the first field of ``config`` whose value its knob does not accept."""
    for field in dataclasses.fields(config):
        valid = field.metadata.get("range")
        value = getattr(config, field.name)
        unset = value is None and field.default is None  # a field whose default None means "not set"
        if valid is not None and not unset and not valid.accepts(value):
            raise ValueError(f"{field.name}: expected {valid.describe()}, got {value!r}")


def typed_overrides(config_class: type, overrides: dict[str, Any], owner: str) -> dict[str, Any]:
    """``overrides`` of ``config_class``'s fields with lists made tuples where the field is a tuple;
    an unknown key or a value of the wrong type is a ValueError that names ``owner`` (e.g. "learner
    'palm'"), the key and what was expected."""
    fields = {f.name for f in dataclasses.fields(config_class)}
    defaults = config_class()
    out = {}
    for key, value in overrides.items():
        if key not in fields:
            raise ValueError(f"{owner}: unknown config key {key!r}; expected {sorted(fields)}")
        default = getattr(defaults, key)
        if isinstance(default, bool) != isinstance(value, bool) or (
            isinstance(default, (int, float)) and not isinstance(value, (int, float))
        ) or (isinstance(default, tuple) and not isinstance(value, (tuple, list))):
            form = f" (a list: e.g. --set '{key}={json.dumps(list(default))}')" if isinstance(default, tuple) else ""
            raise ValueError(f"{owner}: config key {key!r} expected {type(default).__name__}{form}, got {value!r}")
        out[key] = tuple(value) if isinstance(default, tuple) else value
    return out
