"""Rebuild the zoo from its specs and compare hashes (``assistive-marl zoo --rebuild DIR``)."""

from __future__ import annotations

import json
import os
from typing import Any, Sequence

from populations.build import build_populations
from populations.builtin_specs import load_spec
from populations.zoo import ZOO, zoo_path, zoo_spec_path

__all__ = ["compare_hashes", "rebuild_zoo"]


def _files(archive: str) -> dict[str, str]:
    with open(os.path.join(archive, "manifest.json"), encoding="utf-8") as handle:
        return json.load(handle)["files"]


def compare_hashes(shipped: str, rebuilt: str) -> list[str]:
    """The weight files whose sha256 differs between two archives (or that only one has)."""
    a, b = _files(shipped), _files(rebuilt)
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


def rebuild_zoo(out: str, names: Sequence[str] = ZOO, workers: int | None = None) -> dict[str, Any]:
    """Build the named zoo archives from their specs into ``out/NAME`` (one pool for all their runs)
    and compare every weight hash with the shipped archive's; returns {name: differing files}."""
    targets = [(load_spec(zoo_spec_path(name)), os.path.join(out, name)) for name in names]
    build_populations(targets, workers=workers, overwrite=True)
    return {name: compare_hashes(zoo_path(name), os.path.join(out, name)) for name in names}
