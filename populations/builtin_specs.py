"""The built-in population specs, and :func:`load_spec` (a built-in by name, or a JSON file).

Built in (:data:`BUILTIN_SPECS`), after the paper (its supplementary section A):

- ``reacher``: AssistiveReacher-v1, 48 train goals over three quarters of the circle and 16 test
  goals in the held-out quarter [pi, 3 pi / 2); penalties 0.5 and 3 (an active and a passive human),
  seeds 0 and 1 (the quick preset keeps seed 0: 96 train / 32 test members); co-optimized on goals
  from the whole circle. ``reacher-v0``: the first one (v0 env, 16 goals, 24 / 8). ``reacher-far``:
  the same runs (seed 0), the held-out quarter [pi / 4, 3 pi / 4), opposite the idle hand (issue 22).
- ``itch-d1``: 48 itch positions along a line on top of the arm (24 on each limb; around = 0, the
  limb frame's +x, which faces up and forward with the arm in its rest pose); the test part is the stretch
  along 0.38 .. 0.76 of the upper arm (12 positions): 36 / 12.
- ``itch-d2``: 48 positions over the arm's surface (6 along x 4 around per limb); the test part is
  the band of the upper arm just above the elbow (its last 3 rows along, all around): 36 / 12.
- ``itch-d3``: D2's positions x penalties 3, 3.5, 4 x 2 seeds: 216 / 72; one co-optimization run
  per limb for each penalty and seed (12 runs; 6 over both limbs until 2026-12-18).
- ``bathing``: 24 patch centres along the forearm; the 6 in its last quarter (along 0.55-0.8 of the
  length, the band no train human has) held out: 18 train / 6 test (the paper's section F); one run
  of 400 iterations (200 until 2026-12-15).
- ``itch-mini``: 4 forearm itches (3 train / 1 test), 1 run, a small budget: for tests and demos.
"""

from __future__ import annotations

import json
import math
from typing import Any

from populations.specs import CoOptBudget, PopulationSpec

__all__ = ["BUILTIN_SPECS", "load_spec"]


def _reacher(name: str = "reacher", held_out: float = math.pi, seeds: tuple[int, ...] = (0, 1)) -> PopulationSpec:
    """Reacher v1, dense: 16 test goals in the held-out quarter [held_out, held_out + pi / 2), 48 train
    goals spread over the other three; co-optimization draws goals from the whole circle, so the runs
    (humans and experts) do not depend on which quarter is held out."""
    test = [held_out + (i + 0.5) * (math.pi / 2) / 16 for i in range(16)]
    train = [(held_out + math.pi / 2 + (i + 0.5) * (1.5 * math.pi) / 48) % (2 * math.pi) for i in range(48)]
    return PopulationSpec(
        name=name,
        env_id="AssistiveReacher-v1",
        conditions=tuple({"goal_angle": round(a, 5)} for a in train + test),
        splits=("train",) * 48 + ("test",) * 16,
        human_action_penalties=(0.5, 3.0),
        seeds=seeds,
        coopt=CoOptBudget(iterations=250, num_envs=64, phase_iterations=10, lr=2e-4, epochs=6),
        coopt_conditions={"goal_angle": [0.0, 2 * math.pi]},
    )


def _reacher_far() -> PopulationSpec:
    """The reacher with the held-out quarter opposite where the idle robot's hand rests (the hand
    starts 0.15 m below the human, towards goal angle 3 pi / 2; v1's held-out quarter [pi, 3 pi / 2)
    ends there): [pi / 4, 3 pi / 4), the goals farthest from the hand; the quick preset's seed 0."""
    return _reacher("reacher-far", math.pi / 4, seeds=(0,))


def _reacher_v0() -> PopulationSpec:
    """The first reacher population (v0 env, 16 goals, co-optimized on the members' goals only)."""
    angles = [2 * math.pi * i / 16 for i in range(16)]
    held_out = [math.pi <= a < 1.5 * math.pi for a in angles]
    return PopulationSpec(
        name="reacher-v0",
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
    # One co-optimization run per limb, each over the whole line on it: a single run over both limbs
    # settled on the forearm and left the upper arm to weak experts (measured: docs/results.md).
    return PopulationSpec("itch-d1", "ItchScratching-v0", tuple(conditions), tuple(splits),
                          coopt_conditions=[{"itch": {"limb": limb, "along": [0.1, 0.9], "around": 0.0}} for limb in ("fore", "upper")])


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


#: D2 co-optimizes over the whole grid's span: both limbs, along 0.1-0.9, all around.
_D2_RANGE = {"itch": {"limb": ["fore", "upper"], "along": [0.1, 0.9], "around": [0.0, 2 * math.pi]}}


def _itch_d2() -> PopulationSpec:
    conditions, splits = _d2_grid()
    return PopulationSpec("itch-d2", "ItchScratching-v0", tuple(conditions), tuple(splits), coopt_conditions=_D2_RANGE)


def _itch_d3() -> PopulationSpec:
    conditions, splits = _d2_grid()
    # One run per limb and penalty / seed, as D1: runs over both limbs served the held-out upper-arm
    # band less well (test margin 45-83 % of train per run; per limb 83-117 %, docs/populations.md).
    per_limb = [{"itch": {"limb": limb, "along": [0.1, 0.9], "around": [0.0, 2 * math.pi]}} for limb in ("fore", "upper")]
    return PopulationSpec(
        "itch-d3", "ItchScratching-v0", tuple(conditions), tuple(splits),
        human_action_penalties=(3.0, 3.5, 4.0), seeds=(0, 1), coopt_conditions=per_limb,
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
        # 400 iterations (issue 22): at 200 the curve was still climbing and the held-out band's margin was
        # 61 % of train; at 400, 82 % (docs/populations.md)
        coopt=CoOptBudget(iterations=400, num_envs=32, lr=2e-4, epochs=6),
        coopt_conditions={"patch": {"along": [0.2, 0.8]}},
    )


BUILTIN_SPECS = {
    "reacher": _reacher,
    "reacher-v0": _reacher_v0,
    "reacher-far": _reacher_far,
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
