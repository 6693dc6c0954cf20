"""Population specs: which humans to make, as data (a dataclass that reads and writes JSON).

A spec names an env, a list of task conditions (the task part of a condition: a goal angle, an
itch), each with a split ("train" for D_train, "test" for D_test), the human action penalties and
co-optimization seeds, and the co-optimization budget. One co-optimization run is made per
(penalty, seed); it trains a task-conditioned human and robot over all of the spec's conditions,
and every (run, condition) pair is a member of the population. Users write their own specs as
JSON files (``assistive-marl populate my_spec.json``) or build them in Python.

The built-in specs (the paper's settings) are in :mod:`populations.builtin_specs`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

import assistive_marl
from assistive_marl.conditions import resolve_condition
from learners.rl.knobs import knob, knob_defaults
from learners.rl.ppo_config import PPOConfig

__all__ = ["CoOptBudget", "PopulationSpec", "RunSpec", "draw_condition", "in_range"]

SPLITS = ("train", "test")


def draw_condition(ranges: Any, rng: np.random.Generator) -> Any:
    """One draw from a co-optimization range: ``[low, high]`` is uniform, a list of strings a uniform
    choice, a dict is drawn key by key (sorted, so the stream does not depend on key order), anything
    else is fixed."""
    if isinstance(ranges, dict):
        return {key: draw_condition(ranges[key], rng) for key in sorted(ranges)}
    if isinstance(ranges, (list, tuple)):
        if len(ranges) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in ranges):
            low, high = float(ranges[0]), float(ranges[1])
            return float(rng.uniform(low, high))
        if ranges and all(isinstance(v, str) for v in ranges):
            return ranges[int(rng.integers(len(ranges)))]
        raise ValueError(f"co-optimization range {ranges!r}: expected [low, high] or a list of choices")
    return ranges


def in_range(condition: Any, ranges: Any) -> bool:
    """Whether a (task) condition lies in a co-optimization range (the inverse of :func:`draw_condition`)."""
    if isinstance(ranges, dict):
        return isinstance(condition, dict) and all(key in condition and in_range(condition[key], value) for key, value in ranges.items())
    if isinstance(ranges, (list, tuple)):
        if ranges and all(isinstance(v, str) for v in ranges):
            return condition in ranges
        return isinstance(condition, (int, float)) and float(ranges[0]) - 1e-9 <= float(condition) <= float(ranges[1]) + 1e-9
    if isinstance(ranges, (int, float)) and not isinstance(ranges, bool):
        return isinstance(condition, (int, float)) and abs(float(condition) - float(ranges)) <= 1e-9
    return condition == ranges


@dataclass
@knob_defaults(epochs=10, entropy_coeff=0.0)
class CoOptBudget(PPOConfig):
    """How much co-optimization each run gets: PPO's knobs (:class:`~learners.rl.ppo.PPOConfig`, for both
    agents; here 10 epochs and no entropy bonus by default) and the loop's."""

    iterations: int = knob(300, low=1)  #: collector batches (each one episode of every scene)
    num_envs: int = knob(32, low=1)  #: scenes stepped together (B)
    phase_iterations: int = knob(10, low=1)  #: iterations one agent trains while the other is frozen, then they swap
    checkpoint_every: int = knob(20, low=1)  #: iterations between checkpoints
    minibatch_size: int = knob(1024, low=1)  #: transitions per PPO gradient step
    hidden: tuple[int, ...] = knob((64, 64), low=1, integer=True, each=True)  #: hidden sizes of actors and critics

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "CoOptBudget":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"spec coopt: unknown keys {unknown}; expected {sorted(known)}")
        values = dict(data)
        if "hidden" in values:
            values["hidden"] = tuple(int(h) for h in values["hidden"])
        try:  # the knobs are checked when it is made
            return cls(**values)
        except ValueError as err:
            raise ValueError(f"spec coopt.{err}") from None


@dataclass(frozen=True)
class RunSpec:
    """One co-optimization run of a population."""

    run_id: str
    human_action_penalty: float
    seed: int
    #: Index into the spec's list of co-optimization ranges (None: one range, or the members' list).
    region: int | None = None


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
    #: Where co-optimization draws each episode's task: a range over the whole task space (held-out
    #: region included, as the paper co-optimizes), e.g. ``{"goal_angle": [0, 6.2832]}`` (see
    #: :func:`draw_condition`); None draws from ``conditions`` (the members' list) only. A list of
    #: ranges makes one run per range (and penalty and seed), each the expert of the members in it.
    coopt_conditions: dict[str, Any] | list[dict[str, Any]] | None = None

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
        for ranges in self.coopt_ranges() or ():
            if not isinstance(ranges, dict) or "human_action_penalty" in ranges:
                raise ValueError(f"spec {self.name!r}: coopt_conditions: expected a dict of task ranges (no penalty), or a list of them")
            rng = np.random.default_rng(0)
            for _ in range(8):  # a few draws must be valid conditions
                try:
                    resolve_condition(schema, draw_condition(ranges, rng), rng)
                except ValueError as err:
                    raise ValueError(f"spec {self.name!r}: coopt_conditions: {err}") from None
        if isinstance(self.coopt_conditions, (list, tuple)):
            for i, condition in enumerate(self.conditions):
                count = sum(in_range(condition, r) for r in self.coopt_conditions)
                if count != 1:
                    raise ValueError(f"spec {self.name!r}: conditions[{i}] {condition} lies in {count} of the co-optimization "
                                     "ranges; expected exactly one (each member needs one run)")
        for i, condition in enumerate(self.conditions):
            if "human_action_penalty" in condition:
                raise ValueError(f"spec {self.name!r}: conditions[{i}]: the penalty belongs in human_action_penalties")
            try:
                resolve_condition(schema, condition, np.random.default_rng(0))
            except ValueError as err:
                raise ValueError(f"spec {self.name!r}: conditions[{i}]: {err}") from None
        for penalty in self.human_action_penalties:
            resolve_condition(schema, {"human_action_penalty": penalty}, np.random.default_rng(0))
        for what in ("seeds", "human_action_penalties"):  # no run at all: refused here, not by the pool later
            if not getattr(self, what):
                raise ValueError(f"spec {self.name!r}: {what}: expected a non-empty list, got []")
        if len(set(self.seeds)) != len(self.seeds) or len(set(self.human_action_penalties)) != len(self.human_action_penalties):
            raise ValueError(f"spec {self.name!r}: seeds and human_action_penalties must not repeat")

    def coopt_ranges(self) -> list[dict[str, Any]] | None:
        """The co-optimization ranges as a list (None: draw from the members' conditions)."""
        if self.coopt_conditions is None:
            return None
        return list(self.coopt_conditions) if isinstance(self.coopt_conditions, (list, tuple)) else [self.coopt_conditions]

    def runs(self) -> list[RunSpec]:
        regions = [None] if not isinstance(self.coopt_conditions, (list, tuple)) else list(range(len(self.coopt_conditions)))
        return [
            RunSpec(f"p{penalty:g}-s{seed}" + ("" if region is None else f"-r{region}"), float(penalty), int(seed), region)
            for penalty in self.human_action_penalties
            for seed in self.seeds
            for region in regions
        ]

    def run_ranges(self, run: RunSpec) -> dict[str, Any] | None:
        """The range that ``run`` co-optimizes over (None: the members' conditions)."""
        ranges = self.coopt_ranges()
        return None if ranges is None else ranges[run.region or 0]

    def run_condition_indices(self, run: RunSpec, split: str | None = None) -> list[int]:
        """Indices of the conditions whose members ``run`` makes (all of them unless the spec has regions)."""
        return [i for i, (c, s) in enumerate(zip(self.conditions, self.splits))
                if (split is None or s == split) and (run.region is None or in_range(c, self.coopt_conditions[run.region]))]

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["conditions"] = list(self.conditions)
        data["splits"] = list(self.splits)
        data["human_action_penalties"] = list(self.human_action_penalties)
        data["seeds"] = list(self.seeds)
        data["coopt"]["hidden"] = list(self.coopt.hidden)
        if isinstance(self.coopt_conditions, tuple):
            data["coopt_conditions"] = list(self.coopt_conditions)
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
            coopt_conditions=data.get("coopt_conditions"),
        )
