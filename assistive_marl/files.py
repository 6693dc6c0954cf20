"""Files written whole or not at all: the one place that writes to a temporary file beside the target and
renames it over the target, so that a killed run never leaves a half-written file under a real name.

Every layer writes through these (checkpoints, logs, run info, population runs and archives, job
outputs, tables, GIFs, the iiwa's URDF). A reader that lists a directory skips names ending in
``.partial``: what a write in progress, or one killed mid-way, leaves behind.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from typing import Any, Iterator

__all__ = ["PARTIAL_SUFFIX", "atomic_path", "write_atomic", "write_json_atomic"]

#: the suffix of a file being written (never a finished one)
PARTIAL_SUFFIX = ".partial"


def _read_umask() -> int:
    umask = os.umask(0)  # the only way to read it is to set it: done once, at import, not beside other threads' writes
    os.umask(umask)
    return umask


_UMASK = _read_umask()


def _usual_mode() -> int:
    return 0o666 & ~_UMASK


@contextmanager
def atomic_path(path: str) -> Iterator[str]:
    """A temporary path beside ``path`` for a writer that takes a path (safetensors, PIL): when the block
    ends without an error the file replaces ``path`` in one rename; on an error it is removed.
    The directory is made if missing; the file gets the mode a plain ``open`` would give it."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, partial = tempfile.mkstemp(dir=directory, prefix=os.path.basename(path) + ".", suffix=PARTIAL_SUFFIX)
    os.close(fd)
    try:
        yield partial
        os.chmod(partial, _usual_mode())  # mkstemp makes 0600
        os.replace(partial, path)
    except BaseException:
        if os.path.exists(partial):
            os.remove(partial)
        raise


def write_atomic(path: str, data: str | bytes, *, fsync: bool = False) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` whole or not at all; ``fsync`` flushes it to the disk
    before the rename (checkpoints and archives, which a power cut must not leave empty)."""
    with atomic_path(path) as partial:
        with open(partial, "wb") as handle:
            handle.write(data.encode("utf-8") if isinstance(data, str) else data)
            if fsync:
                handle.flush()
                os.fsync(handle.fileno())


def write_json_atomic(path: str, data: Any, *, indent: int | None = 2, sort_keys: bool = False, fsync: bool = False) -> None:
    """``json.dumps(data, indent=indent, sort_keys=sort_keys)`` written with :func:`write_atomic`."""
    write_atomic(path, json.dumps(data, indent=indent, sort_keys=sort_keys), fsync=fsync)
