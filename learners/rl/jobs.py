"""The one job layer: typed jobs, and the one runner that serves ``populate`` and ``reproduce``.

A :class:`Job` is a module-level function called as ``function(*inputs, output, *args)``: it reads the
files or directories ``inputs``, writes ``output`` (a file or a directory) and, last and atomically,
its result as JSON at :meth:`Job.result_path` (so a job whose result file exists is done, and
:meth:`Job.read` gives what running it would return). Its :class:`JobKey` says what it is (population
or spec, robot or co-optimization run, seed), its ``cost`` how long it takes relative to the others.

:func:`run_jobs` reads the finished jobs without running them, then runs the rest longest first
(so the pool's tail is short): inline (one worker), in ``spawn`` worker processes of this machine
(PyBullet and torch start clean in each), or as Ray tasks (``backend="ray"``; ``address`` joins a
running cluster, else one is started here). On Ray no shared disk is assumed: each input's files
travel through Ray's object store (one copy per input), the output's files so far go with the task
(a half-done job resumes from its checkpoint on whichever node takes it), the task runs in a
temporary directory there, and every file it wrote comes back with its result and is written here,
each file atomically and flushed to the disk, the result file last: a driver killed in between leaves
a job that is not done and resumes. A result file that does not parse (truncated by a crash of
another tool, edited by hand) is reported in one warning and its job run again. One bar shows jobs done, running and left,
with an ETA that counts only the jobs that ran.

Stopping: an exception in the main process (SIGINT, or SIGTERM, which the command line turns into
one) terminates the pool's workers and cancels the Ray tasks before it goes on up, so nothing is left
running (while a pool runs the two signals are noted, the workers stopped, then the signal raised
again); every file a worker wrote is whole (written atomically) and the rerun resumes from the last
checkpoints. A pool worker ignores SIGINT (the main process stops it) and dies with its parent (Linux:
a parent-death signal; elsewhere a check of its parent every second), so a main process killed by
SIGKILL leaves no orphan writing into the directory.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import logging
import multiprocessing
import os
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterator, NamedTuple, Sequence

from assistive_marl.files import PARTIAL_SUFFIX, write_atomic
from learners.rl.job_progress import JobProgress
from learners.rl.ray_session import BACKENDS, ray_session

__all__ = ["BACKENDS", "Job", "JobKey", "read_tree", "run_jobs", "write_tree"]

logger = logging.getLogger(__name__)


class JobKey(NamedTuple):
    """What a job is: its population (``spec``), the robot it trains or evaluates (a row label, a
    reference's name, or a co-optimization run's id) and its seed (None for a reference robot)."""

    spec: str
    robot: str
    seed: int | None = None

    def __str__(self) -> str:
        return f"{self.spec}/{self.robot}" + ("" if self.seed is None else f"-s{self.seed}")


@dataclass(frozen=True)
class Job:
    """One unit of work: ``function(*inputs, output, *args)``, with its result JSON at ``result_path``."""

    key: JobKey
    function: Callable[..., Any]  #: module-level (picklable: it runs in another process or node)
    output: str  #: the file or directory the job writes
    inputs: tuple[str, ...] = ()  #: files or directories it reads (shipped to a Ray node)
    args: tuple[Any, ...] = ()  #: plain data after the paths
    result: str = ""  #: the result file, relative to ``output`` ("" when the output is the result file)
    cost: float = 1.0  #: relative running time (``inf`` first): the runner starts the longest jobs first

    @property
    def result_path(self) -> str:
        return os.path.join(self.output, self.result) if self.result else self.output

    def done(self) -> bool:
        """Whether the job finished: its result file (written last, atomically) is there and parses."""
        if not os.path.isfile(self.result_path):
            return False
        try:
            self.read()
        except (OSError, ValueError) as err:
            logger.warning("%s: result unreadable (%s); the job runs again", self.result_path, err)
            return False
        return True

    def read(self) -> Any:
        """A finished job's result, as running it returned it."""
        with open(self.result_path, encoding="utf-8") as handle:
            return json.load(handle)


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


def write_tree(path: str, files: dict[str, bytes], last: str | None = None, fsync: bool = False) -> None:
    """Write ``files`` (as :func:`read_tree` gives them) under ``path``, each file atomically (``fsync``:
    and flushed to the disk); ``last``, a relative path among them (a job's result), is written after
    all the others."""
    for relative, blob in sorted(files.items(), key=lambda item: item[0] == last):
        write_atomic(os.path.join(path, relative) if relative else path, blob, fsync=fsync)


def longest_first(jobs: Sequence[Job]) -> list[Job]:
    """The jobs by cost, largest first (stable): with more jobs than workers, starting the long ones
    first and leaving the short ones to fill the end keeps every worker busy to the last."""
    return sorted(jobs, key=lambda job: -job.cost)


PARENT_CHECK_SECONDS = 1.0  #: where there is no parent-death signal: how often a worker checks that its parent lives
STOP_GRACE_SECONDS = 5.0  #: how long a terminated worker may take to exit before it is killed


def _exit_with_parent(parent: int) -> None:
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(PARENT_CHECK_SECONDS)


def _init_worker(parent: int) -> None:
    """A pool worker: SIGINT ignored (the main process stops the pool), dies with its parent."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:  # it died before the signal was set
            os._exit(1)
    else:
        threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _stop_workers(pool: concurrent.futures.ProcessPoolExecutor) -> None:
    """Cancel what has not started, terminate the workers, and kill those that do not exit in time."""
    pool.shutdown(wait=False, cancel_futures=True)
    children = multiprocessing.active_children()
    for child in children:
        child.terminate()
    deadline = time.monotonic() + STOP_GRACE_SECONDS
    for child in children:
        child.join(max(0.0, deadline - time.monotonic()))
        if child.is_alive():
            child.kill()
            child.join()


SIGNAL_POLL_SECONDS = 0.2  #: how often the main process looks for a stop signal while the pool runs


@contextlib.contextmanager
def _signals_deferred() -> Iterator[list[int]]:
    """While the pool runs, SIGINT and SIGTERM are only noted; on leaving, the first one noted is raised
    again with the handlers as they were (Ctrl-C's KeyboardInterrupt, the command line's StopRequested).
    An exception raised by a handler at an arbitrary point can leave a lock of the pool's machinery held
    (and the pool's shutdown waiting on it); here the workers are stopped first, from the loop's own
    point. Outside the main thread, where handlers cannot be set, nothing is deferred."""
    received: list[int] = []  # the stop signals noted (true once one came)
    if threading.current_thread() is not threading.main_thread():
        yield received
        return
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    previous = {sig: handler for sig, handler in previous.items() if handler not in (None, signal.SIG_IGN)}
    for sig in previous:
        signal.signal(sig, lambda signum, frame: received.append(signum))
    try:
        yield received
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if received:
            signal.raise_signal(received[0])  # its handler raises (or, the default's, ends the process)
            raise KeyboardInterrupt(f"stopped by {signal.Signals(received[0]).name}")  # a handler that returned


def _call(job: Job) -> Any:
    return job.function(*job.inputs, job.output, *job.args)


def _shipped(function: Callable[..., Any], names: list[str], output_name: str, output: dict[str, bytes], args: tuple,
             *inputs: dict[str, bytes]) -> tuple[Any, dict[str, bytes]]:
    """Run a job in a temporary directory of the node that took it; returns its result and output files
    (the inputs come last and each alone: Ray resolves object references only at the top level)."""
    with tempfile.TemporaryDirectory(prefix="assistive-marl-job-") as tmp:
        local_inputs = []
        for index, (files, name) in enumerate(zip(inputs, names)):
            local_inputs.append(os.path.join(tmp, f"in{index}", name))
            write_tree(local_inputs[-1], files)
        out = os.path.join(tmp, "out", output_name)
        os.makedirs(os.path.dirname(out))
        write_tree(out, output)
        result = function(*local_inputs, out, *args)
        return result, read_tree(out)


def run_jobs(jobs: Sequence[Job], workers: int, desc: str, *, backend: str = "local", address: str | None = None,
             read_only: bool = False, on_result: Callable[[JobKey, Any], None] | None = None,
             progress: bool = True) -> dict[JobKey, Any]:
    """Run the jobs (the finished ones are read, not run); results by key. ``read_only``: read the
    finished ones and run nothing. ``on_result(key, result)`` is called as each result comes in;
    ``progress=False`` hides the bar (a job run alone shows its own)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if address is not None and backend != "ray":
        raise ValueError("address: only with backend='ray'")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers: expected a positive int, got {workers!r}")
    if len({job.key for job in jobs}) != len(jobs):
        raise ValueError("jobs: two jobs have the same key")
    ordered = longest_first(jobs)
    done = [job.done() for job in ordered]
    finished = [job for job, ok in zip(ordered, done) if ok]
    left = [] if read_only else [job for job, ok in zip(ordered, done) if not ok]
    results: dict[JobKey, Any] = {}
    bar = JobProgress(len(finished) + len(left), workers, desc, to_run=len(left), disable=not progress)

    def record(key: JobKey, value: Any, ran: bool = True) -> None:
        results[key] = value
        if on_result is not None:
            on_result(key, value)
        bar.finished(ran)

    for job in finished:
        record(job.key, job.read(), ran=False)
    if left and backend == "ray":
        _run_on_ray(left, workers, address, record)
    elif left and workers > 1:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                                    initializer=_init_worker, initargs=(os.getpid(),)) as pool:
            with _signals_deferred() as stop:
                try:
                    futures = {pool.submit(_call, job): job.key for job in left}
                    pending = set(futures)
                    while pending and not stop:
                        ready, pending = concurrent.futures.wait(pending, SIGNAL_POLL_SECONDS,
                                                                 concurrent.futures.FIRST_COMPLETED)
                        for future in ready:
                            record(futures[future], future.result())
                except BaseException:
                    _stop_workers(pool)
                    raise
                if stop:
                    _stop_workers(pool)
    else:
        for job in left:
            record(job.key, _call(job))
    bar.close()
    return results


def _run_on_ray(jobs: list[Job], workers: int, address: str | None, record: Callable[[JobKey, Any], None]) -> None:
    with ray_session(workers, address) as ray:
        remote = ray.remote(num_cpus=1)(_shipped)
        shipped: dict[str, Any] = {}  # one object-store copy per input path
        pending: dict[Any, Job] = {}
        for job in jobs:
            for path in job.inputs:
                if path not in shipped:
                    shipped[path] = ray.put(read_tree(path))
            output = read_tree(job.output) if os.path.exists(job.output) else {}
            names = [os.path.basename(os.path.normpath(path)) for path in job.inputs]
            pending[remote.remote(job.function, names, os.path.basename(os.path.normpath(job.output)), output, job.args,
                                  *[shipped[p] for p in job.inputs])] = job
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                job = pending.pop(ready[0])
                result, files = ray.get(ready[0])
                write_tree(job.output, files, last=job.result, fsync=True)
                record(job.key, result)
        except BaseException:
            for ref in pending:  # a cluster joined at an address lives on: its tasks of this run stop
                ray.cancel(ref, force=True)
            raise
