"""The population zoo: small, verified archives of every setting, shipped in the package.

``Population.load("zoo:NAME")`` (or ``populations.load``, or ``--population zoo:NAME`` on the
command line) loads one with no co-optimization: ``reacher`` (AssistiveReacher-v1, C_H 0.5 and 3,
one seed each: the quick preset's), ``reacher-far`` (the same runs, bit for bit, with the held-out
quarter of goals opposite where the idle robot's hand rests), ``itch-d1``, ``itch-d2``, ``itch-d3`` and ``bathing`` (the
built-in specs). Each is an ordinary archive (manifest, sha256 of every weight file, safetensors),
checked whole at load like any other. The specs they were built from are in ``specs/``;
``assistive-marl zoo --rebuild DIR`` builds them again and compares every weight file's hash with
the shipped one (co-optimization is seeded and bit-reproducible on one machine).
"""

from __future__ import annotations

import os

__all__ = ["ZOO", "ZOO_PREFIX", "resolve_population", "zoo_path", "zoo_spec_path"]

ZOO_PREFIX = "zoo:"
#: the archives shipped, by name
ZOO = ("reacher", "reacher-far", "itch-d1", "itch-d2", "itch-d3", "bathing")
_HERE = os.path.dirname(os.path.abspath(__file__))


def zoo_path(name: str) -> str:
    """The directory of zoo archive ``name``."""
    if name not in ZOO:
        raise ValueError(f"unknown zoo population {name!r}: expected one of {list(ZOO)}")
    return os.path.join(_HERE, name)


def zoo_spec_path(name: str) -> str:
    """The spec file zoo archive ``name`` was built from."""
    zoo_path(name)
    return os.path.join(_HERE, "specs", f"{name}.json")


def resolve_population(reference: str) -> str:
    """An archive directory from ``zoo:NAME`` or a path (returned as given)."""
    if isinstance(reference, str) and reference.startswith(ZOO_PREFIX):
        return zoo_path(reference[len(ZOO_PREFIX):])
    return reference
