"""The population zoo: small, verified archives of every setting, shipped in the package.

``Population.load("zoo:NAME")`` (or ``populations.load``, or ``--population zoo:NAME`` on the
command line) loads one with no co-optimization: ``reacher`` (AssistiveReacher-v1, C_H 0.5 and 3,
one seed each: the quick preset's), ``reacher-far`` (the same runs, bit for bit, with the held-out
quarter of goals opposite where the idle robot's hand rests), ``itch-d1``, ``itch-d2``, ``itch-d3`` and ``bathing`` (the
built-in specs). Each is an ordinary archive (manifest, sha256 of every weight file, safetensors),
checked whole at load like any other. The specs they were built from are in ``specs/``;
``assistive-marl zoo --rebuild DIR`` builds them again and compares every weight file's hash with
the shipped one (co-optimization is seeded and bit-reproducible on one machine).

``draws/`` holds the protocol's population draws (docs/protocol.md): ``itch-d2@i`` for i = 1-9, the
spec's co-optimization run with seed i (draw 0 is ``itch-d2`` itself), each an archive of one
co-optimization run, with its spec in ``specs/draws/``. They load and rebuild by name like the others
(``zoo:itch-d2@3``, ``zoo --rebuild DIR itch-d2@3``); ``assistive-marl zoo`` lists them after the six.
"""

from __future__ import annotations

import os

__all__ = ["ZOO", "ZOO_DRAWS", "ZOO_PREFIX", "resolve_population", "zoo_path", "zoo_spec_path"]

ZOO_PREFIX = "zoo:"
#: the archives shipped, by name
ZOO = ("reacher", "reacher-far", "itch-d1", "itch-d2", "itch-d3", "bathing")
#: the protocol's population draws shipped (``SPEC@i``: the spec's co-optimization run with seed i)
ZOO_DRAWS = tuple(f"itch-d2@{i}" for i in range(1, 10))
_HERE = os.path.dirname(os.path.abspath(__file__))
_DRAWS = "draws"


def zoo_path(name: str) -> str:
    """The directory of zoo archive ``name`` (one of :data:`ZOO` or :data:`ZOO_DRAWS`)."""
    if name in ZOO:
        return os.path.join(_HERE, name)
    if name in ZOO_DRAWS:
        return os.path.join(_HERE, _DRAWS, name)
    raise ValueError(f"unknown zoo population {name!r}: expected one of {list(ZOO)} or a draw {ZOO_DRAWS[0]!r} ... "
                     f"{ZOO_DRAWS[-1]!r}")


def zoo_spec_path(name: str) -> str:
    """The spec file zoo archive ``name`` was built from."""
    zoo_path(name)
    return os.path.join(_HERE, "specs", *((_DRAWS,) if name in ZOO_DRAWS else ()), f"{name}.json")


def resolve_population(reference: str) -> str:
    """An archive directory from ``zoo:NAME`` or a path (returned as given)."""
    if isinstance(reference, str) and reference.startswith(ZOO_PREFIX):
        return zoo_path(reference[len(ZOO_PREFIX):])
    return reference
