"""One writer per directory: an advisory lock that ``reproduce``, ``populate``, ``train`` and ``export``
take on the directory they write, so that two runs on one results directory never interleave.

The lock is ``fcntl.flock`` on a file beside the directory, ``.<name>.lock`` (beside, not inside: a
population archive is replaced whole on a rebuild, and a dot-name is skipped by the globs that read
results). A second writer is refused at once with :class:`DirectoryBusy`, naming the holder's pid,
command and start time. The kernel drops a lock whose holder died (SIGKILL, power cut), so a rerun
takes it over without a stale-lock check. The file is removed on release; a taker that finds the file
replaced under it (released and made again between its open and its lock) tries again.

POSIX only (Linux and macOS): ``fcntl`` has no Windows counterpart here, and the project runs PyBullet
on Linux and macOS.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import sys
import time
from typing import Iterator

__all__ = ["DirectoryBusy", "directory_lock", "lock_path"]


class DirectoryBusy(ValueError):
    """Another live process holds the directory's lock (a ValueError: the command line's one-line error, exit 2)."""


def lock_path(directory: str) -> str:
    """The lock file of ``directory``: ``.<name>.lock`` beside it."""
    directory = os.path.abspath(directory)
    return os.path.join(os.path.dirname(directory), f".{os.path.basename(directory)}.lock")


def _holder(path: str) -> str:
    try:
        with open(path, encoding="utf-8") as handle:
            info = json.load(handle)
        return f"pid {info['pid']} ({info['command']}, since {info['started']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process (its lock file is being written)"


@contextlib.contextmanager
def directory_lock(directory: str, command: str | None = None) -> Iterator[str]:
    """Hold ``directory``'s lock for the block (the directory itself need not exist yet); yields the lock
    file's path. Raises :class:`DirectoryBusy` if a live process holds it."""
    path = lock_path(directory)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    while True:
        handle = open(path, "a+", encoding="utf-8")
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            raise DirectoryBusy(f"{directory}: in use by {_holder(path)}; wait for it or stop it "
                                f"(lock file {path})") from None
        try:
            same = os.stat(path).st_ino == os.fstat(handle.fileno()).st_ino
        except FileNotFoundError:  # released and removed between our open and our lock
            same = False
        if same:
            break
        handle.close()
    try:
        handle.seek(0)
        handle.truncate()
        started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        handle.write(json.dumps({"pid": os.getpid(), "command": command or " ".join(sys.argv[:2]) or "python",
                                 "started": started}))
        handle.flush()
        yield path
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)  # before unlocking: a taker that opened the old file sees it replaced and retries
        handle.close()
