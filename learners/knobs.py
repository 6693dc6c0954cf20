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
import math
from dataclasses import dataclass
from typing import Any

__all__ = ["Range", "check_knobs", "knob"]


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


def check_knobs(config: Any) -> None:
    """A ValueError naming the first field of ``config`` whose value its knob does not accept."""
    for field in dataclasses.fields(config):
        valid = field.metadata.get("range")
        value = getattr(config, field.name)
        if valid is not None and not valid.accepts(value):
            raise ValueError(f"{field.name}: expected {valid.describe()}, got {value!r}")
