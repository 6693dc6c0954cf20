"""``timing.json``: a results directory's wall time per stage, kept per invocation.

Each ``reproduce`` invocation that works on a directory records its own entry under a random id::

    {"invocations": {"3f2a...": {"started": 1734500000.0, "workers": 2, "cpu": "AMD EPYC", "ended": 1734503600.0,
                                 "stages": {"populations": 12.5, "training and evaluation": 3580.1,
                                            "peak RSS MB (largest job)": 597.0}}},
     "populations": 12.5, "training and evaluation": 3580.1, "peak RSS MB (largest job)": 597.0}

The flat keys beside ``invocations`` are the totals (times summed over invocations, a peak the
largest), for a reader who wants one figure. Ids, not a running sum, so that a directory copied out,
run on, and exported back (or two copies run side by side, each on its own learners, and both
exported into one) counts every invocation once: :func:`merge_invocations` unions by id. A file
written before invocations were kept (flat keys only) reads as one invocation, ``LEGACY_ID``.
"""
from __future__ import annotations

import json
import os
import time
import uuid
from typing import Any

from assistive_marl.files import write_json_atomic
from learners.rl.resources import machine_record

__all__ = ["LEGACY_ID", "PEAK_PREFIX", "TIMING_FILE", "Invocation", "busy_seconds", "merge_invocations",
           "read_invocations", "timing_totals", "write_timing"]

TIMING_FILE = "timing.json"
#: timing.json's keys that hold a peak resident memory (the largest over jobs and invocations), not a time
PEAK_PREFIX = "peak RSS MB"
#: the one invocation a timing.json of flat totals (written before invocations were kept) stands for
LEGACY_ID = "before invocations were kept"


class Invocation:
    """This invocation's entry: ``record(stages)`` rewrites the file with its stages so far (atomic),
    so a killed invocation counts up to its last record."""

    def __init__(self, out: str, workers: int) -> None:
        self.path = os.path.join(out, TIMING_FILE)
        self.id = uuid.uuid4().hex
        self.about = {"started": time.time(), "workers": int(workers), "cpu": machine_record()["cpu"]}
        self.earlier = read_invocations(self.path)

    def record(self, stages: dict[str, float]) -> dict[str, dict[str, Any]]:
        """Write the earlier invocations and this one's ``stages``; returns them all."""
        entry = {**self.about, "ended": time.time(), "stages": {k: float(v) for k, v in stages.items()}}
        invocations = {**self.earlier, self.id: entry}
        write_timing(self.path, invocations)
        return invocations


def read_invocations(path: str) -> dict[str, dict[str, Any]]:
    """The invocations recorded in ``path`` ({} if there is no file)."""
    if not os.path.isfile(path):
        return {}
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: expected a timing.json (JSON object), could not parse it: {error}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a timing.json (JSON object), got {type(data).__name__}")
    if "invocations" in data:
        invocations = data["invocations"]
        if not isinstance(invocations, dict) or not all(isinstance(v, dict) and isinstance(v.get("stages"), dict)
                                                        for v in invocations.values()):
            raise ValueError(f"{path}: expected 'invocations' to map ids to {{'stages': {{...}}}}")
        return invocations
    stages = {k: float(v) for k, v in data.items()}
    return {LEGACY_ID: {"stages": stages}} if stages else {}


def timing_totals(invocations: dict[str, dict[str, Any]]) -> dict[str, float]:
    """Each stage's seconds summed over invocations; a peak (``PEAK_PREFIX``) the largest."""
    totals: dict[str, float] = {}
    for entry in invocations.values():
        for key, value in entry["stages"].items():
            before = totals.get(key, 0.0)
            totals[key] = max(before, float(value)) if key.startswith(PEAK_PREFIX) else before + float(value)
    return totals


def busy_seconds(invocations: dict[str, dict[str, Any]]) -> float | None:
    """Wall-clock seconds in which at least one invocation ran (the union of their [started, ended]);
    None if any invocation lacks its times (a legacy entry). Below the summed time when some ran at once."""
    spans = sorted((float(e["started"]), float(e["ended"])) for e in invocations.values() if "started" in e and "ended" in e)
    if not spans or len(spans) < len(invocations):
        return None
    total, (start, end) = 0.0, spans[0]
    for begin, finish in spans[1:]:
        if begin > end:
            total, start, end = total + end - start, begin, finish
        else:
            end = max(end, finish)
    return total + end - start


def merge_invocations(into: dict[str, dict[str, Any]], other: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Both directories' invocations, each once: an id in both is the same invocation, and ``other``'s
    entry (the copy it went on in) is the later one."""
    merged = dict(into)
    for key, entry in other.items():
        if key not in merged or float(entry.get("ended", 0.0)) >= float(merged[key].get("ended", 0.0)):
            merged[key] = entry
    return merged


def write_timing(path: str, invocations: dict[str, dict[str, Any]]) -> None:
    """``path`` as the module docstring shows: the totals, then every invocation (written whole or not at all)."""
    write_json_atomic(path, {**timing_totals(invocations), "invocations": invocations})
