"""Where ``reproduce``'s jobs run: inline, on a local process pool, or as Ray tasks on a cluster.

A job is ``(key, function, args)``; its first argument is a population archive directory and the
argument at ``out_arg`` its output (a run directory, or a JSON file for a reference job). Locally
(``backend="local"``) the functions run in ``spawn`` worker processes on this machine's disk. On Ray
(``backend="ray"``; ``address`` joins a running cluster, else one is started on this machine) no
shared disk is assumed: the archive's files travel to the task through Ray's object store (one copy
per archive), the output's files so far go with it (a half-trained run resumes from its checkpoint
on whichever node takes it), the task runs in a temporary directory there, and every file it wrote
comes back with its result and is written here, each file atomically, before the job counts as done.
Progress shows jobs done, running and left, with an ETA.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import tempfile
from typing import Any, Callable

from assistive_marl.files import PARTIAL_SUFFIX, write_atomic
from learners.rl.job_progress import JobProgress
from learners.rl.ray_session import BACKENDS, ray_session

__all__ = ["BACKENDS", "read_tree", "run_jobs", "write_tree"]

Job = tuple[str, Callable[..., Any], tuple]


def read_tree(path: str) -> dict[str, bytes]:
    """Every file under ``path`` ({"": bytes} for a file; {} where nothing exists), by relative path."""
    if os.path.isfile(path):
        with open(path, "rb") as handle:
            return {"": handle.read()}
    files = {}
    for root, _, names in os.walk(path):
        for name in names:
            if name.endswith(PARTIAL_SUFFIX):
                continue
            full = os.path.join(root, name)
            with open(full, "rb") as handle:
                files[os.path.relpath(full, path)] = handle.read()
    return files


def write_tree(path: str, files: dict[str, bytes]) -> None:
    """Write ``files`` (as :func:`read_tree` gives them) under ``path``, each file atomically."""
    for relative, blob in files.items():
        write_atomic(os.path.join(path, relative) if relative else path, blob)


def _shipped(function: Callable[..., Any], args: tuple, out_arg: int, archive: dict[str, bytes],
             output: dict[str, bytes]) -> tuple[Any, dict[str, bytes]]:
    """Run a job in a temporary directory of the node that took it; returns its result and output files."""
    with tempfile.TemporaryDirectory(prefix="assistive-marl-job-") as tmp:
        archive_dir = os.path.join(tmp, "population")
        write_tree(archive_dir, archive)
        out = os.path.join(tmp, "out", os.path.basename(args[out_arg]))
        os.makedirs(os.path.dirname(out))
        write_tree(out, output)
        local = list(args)
        local[0], local[out_arg] = archive_dir, out
        result = function(*local)
        return result, read_tree(out)


def run_jobs(jobs: list[Job], workers: int, desc: str, *, backend: str = "local", address: str | None = None,
             out_arg: int = 1, on_result: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the jobs; results by key. ``out_arg`` is the index of every job's output argument (used on
    Ray, where outputs travel back); ``on_result(key)`` is called as each job's result comes in."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError("address: only with backend='ray'")
    results: dict[str, Any] = {}
    progress = JobProgress(len(jobs), workers, desc)

    def finished(key: str, value: Any) -> None:
        results[key] = value
        if on_result is not None:
            on_result(key)
        progress.finished()

    if backend == "ray":
        _run_on_ray(jobs, workers, address, out_arg, finished)
    elif workers <= 1:
        for key, function, args in jobs:
            finished(key, function(*args))
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(function, *args): key for key, function, args in jobs}
            for future in concurrent.futures.as_completed(futures):
                finished(futures[future], future.result())
    progress.close()
    return results


def _run_on_ray(jobs: list[Job], workers: int, address: str | None, out_arg: int,
                finished: Callable[[str, Any], None]) -> None:
    with ray_session(workers, address) as ray:
        remote = ray.remote(num_cpus=1)(_shipped)
        archives: dict[str, Any] = {}
        pending: dict[Any, tuple[str, str]] = {}
        for key, function, args in jobs:
            if args[0] not in archives:
                archives[args[0]] = ray.put(read_tree(args[0]))
            out = args[out_arg]
            output = read_tree(out) if os.path.exists(out) else {}
            pending[remote.remote(function, args, out_arg, archives[args[0]], output)] = (key, out)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            key, out = pending.pop(ready[0])
            result, files = ray.get(ready[0])
            write_tree(out, files)
            finished(key, result)
