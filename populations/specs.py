"""Population specs: which humans to make, as data (a dataclass that reads and writes JSON).

A spec names an env, a list of task conditions (the task part of a condition: a goal angle, an
itch), each with a split ("train" for D_train, "test" for D_test), the human action penalties and
co-optimization seeds, and the co-optimization budget. One co-optimization run is made per
(penalty, seed); it trains a task-conditioned human and robot over all of the spec's conditions,
and every (run, condition) pair is a member of the population. Users write their own specs as
JSON files (``assistive-marl populate my_spec.json``) or build them in Python.

Built in (:data:`BUILTIN_SPECS`), after PALM (seed section A, REFERENCE.md):

- ``reacher``: 16 goals evenly spaced on the circle; the 4 in the quarter [pi, 3 pi / 2) are held
  out; penalties 0.5 and 3 (an active and a passive human), 1 seed: 24 train / 8 test members.
- ``itch-d1``: 48 itch positions along a line on top of the arm (24 on each limb; around = 0, the
  limb frame's +x, which faces up and forward with the arm in its rest pose); the test part is the stretch
  along 0.38 .. 0.76 of the upper arm (12 positions): 36 / 12.
- ``itch-d2``: 48 positions over the arm's surface (6 along x 4 around per limb); the test part is
  the band of the upper arm just above the elbow (its last 3 rows along, all around): 36 / 12.
- ``itch-d3``: D2's positions x penalties 3, 3.5, 4 x 2 seeds: 216 / 72.
- ``bathing``: 24 patch centres along the forearm; the 6 in its last quarter (along 0.55-0.8 of the
  length, the band no train human has) held out: 18 train / 6 test (seed section F).
- ``itch-mini``: 4 forearm itches (3 train / 1 test), 1 run, a small budget: for tests and demos.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import assistive_marl
from assistive_marl.conditions import resolve_condition

__all__ = ["CoOptBudget", "PopulationSpec", "RunSpec", "BUILTIN_SPECS", "load_spec"]

SPLITS = ("train", "test")


@dataclass(frozen=True)
class CoOptBudget:
    """How much co-optimization each run gets."""

    iterations: int = 300  #: collector batches (each one episode of every scene)
    num_envs: int = 32  #: scenes stepped together (B)
    phase_iterations: int = 10  #: iterations one agent trains while the other is frozen, then they swap
    checkpoint_every: int = 20  #: iterations between checkpoints
    lr: float = 3e-4  #: PPO learning rate of both agents
    epochs: int = 10  #: PPO passes over each batch
    entropy_coeff: float = 0.0  #: PPO entropy bonus
    hidden: tuple[int, ...] = (64, 64)  #: hidden sizes of actors and critics

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "CoOptBudget":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"spec coopt: unknown keys {unknown}; expected {sorted(known)}")
        values = dict(data)
        if "hidden" in values:
            values["hidden"] = tuple(int(h) for h in values["hidden"])
        budget = cls(**values)
        for name in ("iterations", "num_envs", "phase_iterations", "checkpoint_every", "epochs"):
            value = getattr(budget, name)
            if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
                raise ValueError(f"spec coopt.{name}: expected a positive int, got {value!r}")
        if not (isinstance(budget.lr, (int, float)) and math.isfinite(budget.lr) and budget.lr > 0):
            raise ValueError(f"spec coopt.lr: expected a positive number, got {budget.lr!r}")
        if not (isinstance(budget.entropy_coeff, (int, float)) and math.isfinite(budget.entropy_coeff) and budget.entropy_coeff >= 0):
            raise ValueError(f"spec coopt.entropy_coeff: expected a number >= 0, got {budget.entropy_coeff!r}")
        return budget


@dataclass(frozen=True)
class RunSpec:
    """One co-optimization run of a population."""

    run_id: str
    human_action_penalty: float
    seed: int


@dataclass(frozen=True)
class PopulationSpec:
    name: str
    env_id: str
    #: Task parts of the conditions (no ``human_action_penalty``), one per potential member.
    conditions: tuple[dict[str, Any], ...]
    #: "train" or "test", one per condition.
    splits: tuple[str, ...]
    human_action_penalties: tuple[float, ...] = (3.5,)
    seeds: tuple[int, ...] = (0,)
    coopt: CoOptBudget = field(default_factory=CoOptBudget)
    #: Extra keyword arguments for the env (the same for every run).
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        assistive_marl.spec(self.env_id)  # a clear error for an unknown env
        if len(self.conditions) != len(self.splits) or not self.conditions:
            raise ValueError(
                f"spec {self.name!r}: expected one split per condition, got {len(self.conditions)} conditions "
                f"and {len(self.splits)} splits"
            )
        for i, split in enumerate(self.splits):
            if split not in SPLITS:
                raise ValueError(f"spec {self.name!r}: splits[{i}]: expected 'train' or 'test', got {split!r}")
        schema = assistive_marl.spec(self.env_id).load().condition_schema
        import numpy as np

        for i, condition in enumerate(self.conditions):
            if "human_action_penalty" in condition:
                raise ValueError(f"spec {self.name!r}: conditions[{i}]: the penalty belongs in human_action_penalties")
            try:
                resolve_condition(schema, condition, np.random.default_rng(0))
            except ValueError as err:
                raise ValueError(f"spec {self.name!r}: conditions[{i}]: {err}") from None
        for penalty in self.human_action_penalties:
            resolve_condition(schema, {"human_action_penalty": penalty}, np.random.default_rng(0))
        if len(set(self.seeds)) != len(self.seeds) or len(set(self.human_action_penalties)) != len(self.human_action_penalties):
            raise ValueError(f"spec {self.name!r}: seeds and human_action_penalties must not repeat")

    def runs(self) -> list[RunSpec]:
        return [
            RunSpec(f"p{penalty:g}-s{seed}", float(penalty), int(seed))
            for penalty in self.human_action_penalties
            for seed in self.seeds
        ]

    def split_indices(self, split: str) -> list[int]:
        return [i for i, s in enumerate(self.splits) if s == split]

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["conditions"] = list(self.conditions)
        data["splits"] = list(self.splits)
        data["human_action_penalties"] = list(self.human_action_penalties)
        data["seeds"] = list(self.seeds)
        data["coopt"]["hidden"] = list(self.coopt.hidden)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PopulationSpec":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"population spec: unknown keys {unknown}; expected {sorted(known)}")
        missing = sorted({"name", "env_id", "conditions", "splits"} - set(data))
        if missing:
            raise ValueError(f"population spec: missing keys {missing}")
        return cls(
            name=str(data["name"]),
            env_id=str(data["env_id"]),
            conditions=tuple(dict(c) for c in data["conditions"]),
            splits=tuple(data["splits"]),
            human_action_penalties=tuple(float(p) for p in data.get("human_action_penalties", (3.5,))),
            seeds=tuple(int(s) for s in data.get("seeds", (0,))),
            coopt=CoOptBudget.from_dict(data.get("coopt", {})),
            env_kwargs=dict(data.get("env_kwargs", {})),
        )


def _reacher() -> PopulationSpec:
    angles = [2 * math.pi * i / 16 for i in range(16)]
    held_out = [math.pi <= a < 1.5 * math.pi for a in angles]
    return PopulationSpec(
        name="reacher",
        env_id="AssistiveReacher-v0",
        conditions=tuple({"goal_angle": a} for a in angles),
        splits=tuple("test" if h else "train" for h in held_out),
        human_action_penalties=(0.5, 3.0),
        seeds=(0,),
        coopt=CoOptBudget(iterations=250, num_envs=64, phase_iterations=10, lr=2e-4, epochs=6),
    )


def _line(count: int) -> list[float]:
    return [0.1 + 0.8 * i / (count - 1) for i in range(count)]


def _itch_d1() -> PopulationSpec:
    conditions, splits = [], []
    for limb in ("fore", "upper"):
        for i, along in enumerate(_line(24)):
            conditions.append({"itch": {"limb": limb, "along": round(along, 4), "around": 0.0}})
            held = limb == "upper" and 8 <= i <= 19  # along 0.38 .. 0.76
            splits.append("test" if held else "train")
    return PopulationSpec("itch-d1", "ItchScratching-v0", tuple(conditions), tuple(splits))


def _d2_grid() -> tuple[list[dict[str, Any]], list[str]]:
    conditions, splits = [], []
    alongs = [0.1 + 0.16 * i for i in range(6)]
    arounds = [math.pi / 4 + i * math.pi / 2 for i in range(4)]
    for limb in ("fore", "upper"):
        for row, along in enumerate(alongs):
            for around in arounds:
                conditions.append({"itch": {"limb": limb, "along": round(along, 4), "around": round(around, 4)}})
                splits.append("test" if limb == "upper" and row >= 3 else "train")
    return conditions, splits


def _itch_d2() -> PopulationSpec:
    conditions, splits = _d2_grid()
    return PopulationSpec("itch-d2", "ItchScratching-v0", tuple(conditions), tuple(splits))


def _itch_d3() -> PopulationSpec:
    conditions, splits = _d2_grid()
    return PopulationSpec(
        "itch-d3", "ItchScratching-v0", tuple(conditions), tuple(splits),
        human_action_penalties=(3.0, 3.5, 4.0), seeds=(0, 1),
    )


def _itch_mini() -> PopulationSpec:
    alongs = (0.3, 0.5, 0.7, 0.9)
    return PopulationSpec(
        "itch-mini", "ItchScratching-v0",
        conditions=tuple({"itch": {"limb": "fore", "along": a, "around": 0.0}} for a in alongs),
        splits=("train", "train", "train", "test"),
        coopt=CoOptBudget(iterations=4, num_envs=4, phase_iterations=2, checkpoint_every=2),
    )


def _bathing() -> PopulationSpec:
    train = [0.2 + (0.53 - 0.2) * i / 17 for i in range(18)]
    test = [0.57 + (0.8 - 0.57) * i / 5 for i in range(6)]
    return PopulationSpec(
        "bathing", "BedBathing-v0",
        conditions=tuple({"patch": {"along": round(a, 4)}} for a in train + test),
        splits=("train",) * 18 + ("test",) * 6,
        coopt=CoOptBudget(iterations=200, num_envs=32, lr=2e-4, epochs=6),
    )


BUILTIN_SPECS = {
    "reacher": _reacher,
    "itch-d1": _itch_d1,
    "itch-d2": _itch_d2,
    "itch-d3": _itch_d3,
    "bathing": _bathing,
    "itch-mini": _itch_mini,
}


def load_spec(name_or_path: str) -> PopulationSpec:
    """A built-in spec by name, or a spec from a JSON file."""
    if name_or_path in BUILTIN_SPECS:
        return BUILTIN_SPECS[name_or_path]()
    if not name_or_path.endswith(".json"):
        raise ValueError(f"unknown population spec {name_or_path!r}: expected one of {sorted(BUILTIN_SPECS)} or a .json file")
    try:
        with open(name_or_path, encoding="utf-8") as handle:
            data = json.load(handle)
    except FileNotFoundError:
        raise ValueError(f"population spec file {name_or_path!r} does not exist") from None
    except json.JSONDecodeError as err:
        raise ValueError(f"population spec file {name_or_path!r} is not valid JSON: {err}") from None
    return PopulationSpec.from_dict(data)
