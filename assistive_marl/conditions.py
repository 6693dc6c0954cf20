"""Conditions: who the human is, declared as data and checked with clear errors.

A condition is a (possibly nested) dict such as
``{"itch": {"limb": "fore", "along": 0.4, "around": 1.0}, "human_action_penalty": 3.5}``.
Each env declares a *schema*: a nested dict whose leaves are :class:`Interval` or :class:`Choice`
fields. :func:`resolve_condition` fills the keys a user left out from the env's default
distribution (with the env's own RNG) and rejects unknown keys and out-of-range values with a
``ValueError`` that names the key and what was expected.

The RNG is consumed the same way whatever the user gave (every field is drawn, then overridden),
so passing part of a condition never shifts the random stream of the rest of the episode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Union

import numpy as np

__all__ = ["Interval", "Choice", "Schema", "resolve_condition", "schema_table"]


@dataclass(frozen=True)
class Interval:
    """A real-valued field: valid in [low, high]; drawn uniformly from [sample_low, sample_high]."""

    low: float
    high: float
    sample_low: float | None = None
    sample_high: float | None = None
    doc: str = ""

    def sample(self, rng: np.random.Generator) -> float:
        lo = self.low if self.sample_low is None else self.sample_low
        hi = self.high if self.sample_high is None else self.sample_high
        return float(rng.uniform(lo, hi))

    def check(self, path: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(
                f"condition key {path!r}: expected a number in [{self.low}, {self.high}], got {value!r}"
            )
        value = float(value)
        if not math.isfinite(value) or not (self.low <= value <= self.high):
            raise ValueError(
                f"condition key {path!r}: expected a value in [{self.low}, {self.high}], got {value!r}"
            )
        return value

    def describe(self) -> str:
        lo = self.low if self.sample_low is None else self.sample_low
        hi = self.high if self.sample_high is None else self.sample_high
        return f"number in [{self.low:g}, {self.high:g}]; default draw U[{lo:g}, {hi:g}]"


@dataclass(frozen=True)
class Choice:
    """A categorical field; drawn uniformly from ``options`` by default."""

    options: tuple[str, ...]
    doc: str = ""

    def sample(self, rng: np.random.Generator) -> str:
        return self.options[int(rng.integers(len(self.options)))]

    def check(self, path: str, value: Any) -> str:
        if value not in self.options:
            raise ValueError(f"condition key {path!r}: expected one of {list(self.options)}, got {value!r}")
        return str(value)

    def describe(self) -> str:
        return f"one of {', '.join(repr(o) for o in self.options)}; default draw uniform"


Field = Union[Interval, Choice]
Schema = Mapping[str, Union[Field, "Schema"]]


def resolve_condition(
    schema: Schema, given: Mapping[str, Any] | None, rng: np.random.Generator, _path: str = ""
) -> dict[str, Any]:
    """Return a full, validated condition: ``given`` checked against ``schema``, the rest drawn."""
    if given is None:
        given = {}
    if not isinstance(given, Mapping):
        where = f"condition key {_path!r}" if _path else "condition"
        raise ValueError(f"{where}: expected a dict with keys {sorted(schema)}, got {given!r}")
    unknown = sorted(set(given) - set(schema))
    if unknown:
        key = f"{_path}.{unknown[0]}" if _path else unknown[0]
        raise ValueError(f"unknown condition key {key!r}: expected keys {sorted(schema)}")
    out: dict[str, Any] = {}
    for name, field in schema.items():
        path = f"{_path}.{name}" if _path else name
        if isinstance(field, Mapping):
            out[name] = resolve_condition(field, given.get(name), rng, path)
        else:
            drawn = field.sample(rng)
            out[name] = field.check(path, given[name]) if name in given else drawn
    return out


def schema_table(schema: Schema, _prefix: str = "") -> list[tuple[str, str, str]]:
    """Rows (key, accepted values, meaning) for an env's doc page."""
    rows: list[tuple[str, str, str]] = []
    for name, field in schema.items():
        path = f"{_prefix}.{name}" if _prefix else name
        if isinstance(field, Mapping):
            rows.extend(schema_table(field, path))
        else:
            rows.append((path, field.describe(), field.doc))
    return rows
