"""Files written whole or not at all: the one place that writes to a temporary file beside the target and
renames it over the target, so that a killed run never leaves a half-written file under a real name.

Every layer writes through these (checkpoints, logs, run info, population runs and archives, job
outputs, tables, GIFs, the iiwa's URDF). A reader that lists a directory skips names ending in
``.partial``: what a write in progress, or one killed mid-way, leaves behind; a writer that holds its
directory's lock (:mod:`assistive_marl.locks`) removes them at start (:func:`remove_orphans`), with the
``.writing-`` staging folders of an interrupted archive write. ``fsync`` writes (checkpoints, archives,
job results) flush the file and then its directory, so that a power cut leaves the old file or the
new, never a name pointing at lost data.

Kill points, for tests: with ``ASSISTIVE_MARL_KILL_AT_WRITE=N`` in its environment a process SIGKILLs
itself at its N-th write, after the temporary file is written and before the rename (what a kill or a
power cut at the worst moment leaves); ``N:NAME`` counts only writes whose file name contains NAME.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import tempfile
from contextlib import contextmanager
from typing import Any, Iterable, Iterator

__all__ = ["KILL_AT_WRITE_VARIABLE", "PARTIAL_SUFFIX", "STAGING_MARK", "atomic_path", "copy_entries", "copy_folder", "fsync_directory",
           "remove_orphans", "sync_tree", "write_atomic", "write_json_atomic"]

#: the suffix of a file being written (never a finished one)
PARTIAL_SUFFIX = ".partial"
#: in the name of a folder being assembled beside its target (a population archive)
STAGING_MARK = ".writing-"
#: the environment variable of the test kill point (see the module docstring)
KILL_AT_WRITE_VARIABLE = "ASSISTIVE_MARL_KILL_AT_WRITE"
_writes_seen = 0


def _read_umask() -> int:
    umask = os.umask(0)  # the only way to read it is to set it: done once, at import, not beside other threads' writes
    os.umask(umask)
    return umask


_UMASK = _read_umask()


def _usual_mode() -> int:
    return 0o666 & ~_UMASK


def fsync_directory(directory: str) -> None:
    """Flush a directory's entries (a rename into it, a removal) to the disk."""
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _kill_point(path: str) -> None:
    """SIGKILL this process at the write the test kill point names (no-op without the variable)."""
    global _writes_seen
    wanted = os.environ.get(KILL_AT_WRITE_VARIABLE)
    if not wanted:
        return
    count, _, name = wanted.partition(":")
    if name and name not in os.path.basename(path):
        return
    _writes_seen += 1
    if _writes_seen == int(count):
        os.kill(os.getpid(), signal.SIGKILL)


@contextmanager
def atomic_path(path: str, *, fsync: bool = False) -> Iterator[str]:
    """A temporary path beside ``path`` for a writer that takes a path (safetensors, PIL): when the block
    ends without an error the file replaces ``path`` in one rename; on an error it is removed.
    The directory is made if missing; the file gets the mode a plain ``open`` would give it.
    ``fsync``: the file, then after the rename its directory, are flushed to the disk."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, partial = tempfile.mkstemp(dir=directory, prefix=os.path.basename(path) + ".", suffix=PARTIAL_SUFFIX)
    os.close(fd)
    try:
        yield partial
        os.chmod(partial, _usual_mode())  # mkstemp makes 0600
        if fsync:
            with open(partial, "rb") as handle:
                os.fsync(handle.fileno())
        _kill_point(path)
        os.replace(partial, path)
        if fsync:
            fsync_directory(directory)
    except BaseException:
        if os.path.exists(partial):
            os.remove(partial)
        raise


def sync_tree(root: str) -> None:
    """fsync every file and folder under ``root`` (a job's output, before the result file that says it is done)."""
    for here, _, files in os.walk(root):
        for name in files:
            with open(os.path.join(here, name), "rb") as handle:
                os.fsync(handle.fileno())
        fsync_directory(here)


def copy_entries(source: str, target: str, names: Iterable[str]) -> None:
    """Each of ``names`` (files or folders of ``source``) not yet in ``target`` copied there, each arriving whole in one
    rename (a folder by :func:`copy_folder`, its files being written left out); ``target`` made if missing."""
    os.makedirs(target, exist_ok=True)
    for name in names:
        origin, destination = os.path.join(source, name), os.path.join(target, name)
        if os.path.exists(destination):
            continue
        if os.path.isdir(origin):
            copy_folder(origin, destination, skip_unfinished=True)
        else:
            with atomic_path(destination, fsync=True) as partial:
                shutil.copyfile(origin, partial)


def copy_folder(source: str, target: str, *, skip_unfinished: bool = False) -> None:
    """``source`` copied to ``target`` (which must not exist), arriving in one rename from a staging folder
    beside it, flushed to the disk: a killed copy leaves only the staging folder, which the next copy (or
    :func:`remove_orphans`) clears. ``skip_unfinished``: files and folders being written in ``source`` left out."""
    staging = target + STAGING_MARK + "copy"
    shutil.rmtree(staging, ignore_errors=True)
    ignore = shutil.ignore_patterns(f"*{PARTIAL_SUFFIX}", f"*{STAGING_MARK}*") if skip_unfinished else None
    shutil.copytree(source, staging, ignore=ignore)
    sync_tree(staging)
    os.rename(staging, target)
    fsync_directory(os.path.dirname(os.path.abspath(target)))


def remove_orphans(root: str) -> list[str]:
    """Remove what interrupted writes left under ``root``: ``.partial`` files and ``.writing-`` staging
    folders. Only for a caller that holds the lock of ``root`` (another writer's are in progress);
    returns the paths removed."""
    removed = []
    for here, folders, files in os.walk(root):
        for name in list(folders):
            if STAGING_MARK in name:
                shutil.rmtree(os.path.join(here, name), ignore_errors=True)
                removed.append(os.path.join(here, name))
                folders.remove(name)
        for name in files:
            if name.endswith(PARTIAL_SUFFIX):
                os.remove(os.path.join(here, name))
                removed.append(os.path.join(here, name))
    return removed


def write_atomic(path: str, data: str | bytes, *, fsync: bool = False) -> None:
    """Write ``data`` (text as UTF-8) to ``path`` whole or not at all; ``fsync`` flushes it to the disk
    before the rename (checkpoints and archives, which a power cut must not leave empty)."""
    with atomic_path(path, fsync=fsync) as partial:
        with open(partial, "wb") as handle:
            handle.write(data.encode("utf-8") if isinstance(data, str) else data)


def write_json_atomic(path: str, data: Any, *, indent: int | None = 2, sort_keys: bool = False, fsync: bool = False) -> None:
    """``json.dumps(data, indent=indent, sort_keys=sort_keys)`` written with :func:`write_atomic`."""
    write_atomic(path, json.dumps(data, indent=indent, sort_keys=sort_keys), fsync=fsync)
