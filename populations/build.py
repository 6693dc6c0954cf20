"""Build a population archive: run every co-optimization job of a spec, then assemble the archive.

Jobs are independent: locally they are separate processes (``concurrent.futures`` with the
``spawn`` start method, so PyBullet and torch start clean in each), on Ray they are Ray tasks
(``ray.init()`` on this machine, or ``ray.init(address=...)`` to join a cluster). Each job works in
``<out>.runs/<run_id>/``; a job killed half-way resumes from its checkpoint when ``populate`` is run
again, and finished jobs are not run twice. The archive at ``<out>`` appears only when every job
has finished (atomically, see :mod:`populations.archive`).
"""

from __future__ import annotations

import concurrent.futures
import logging
import multiprocessing
import os
from typing import Any, Callable

from populations.archive import RunResult, write_archive
from populations.specs import PopulationSpec, RunSpec

__all__ = ["build_population", "BACKENDS"]

logger = logging.getLogger(__name__)
BACKENDS = ("local", "ray")


def _job(spec_data: dict[str, Any], run_data: dict[str, Any], run_dir: str, progress: bool) -> dict[str, Any]:
    """One co-optimization run, in a worker process or Ray task (arguments and result are plain data)."""
    from populations.coopt import run_coopt  # imported in the worker: torch starts there

    spec = PopulationSpec.from_dict(spec_data)
    result = run_coopt(spec, RunSpec(**run_data), run_dir, progress=progress)
    data = dict(result.__dict__)
    # The weights travel back with the result, so a Ray worker on another machine needs no shared disk.
    data["blobs"] = {}
    for role, path in (("human", result.human_file), ("robot", result.robot_file)):
        with open(path, "rb") as handle:
            data["blobs"][role] = handle.read()
    return data


def build_population(
    spec: PopulationSpec,
    out: str,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    overwrite: bool = False,
    on_run_done: Callable[[RunResult], None] | None = None,
) -> str:
    """Run the spec's jobs on ``backend`` and write the archive at ``out``; returns its path."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: expected a positive int, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError("address: only with backend='ray'")
    out = os.path.abspath(out)
    if os.path.exists(out) and not overwrite:
        raise ValueError(f"{out}: already exists (choose another --out or remove it)")
    work = out + ".runs"
    runs = spec.runs()
    jobs = [(spec.to_dict(), run.__dict__, os.path.join(work, run.run_id)) for run in runs]
    count = workers or min(len(runs), os.cpu_count() or 1)
    progress = len(runs) == 1  # one job: its own progress bar; several: one line per finished job
    results: list[RunResult] = []

    def done(data: dict[str, Any]) -> None:
        blobs = data.pop("blobs")
        local_dir = os.path.join(work, data["run_id"])
        os.makedirs(local_dir, exist_ok=True)
        for role, blob in blobs.items():
            path = os.path.join(local_dir, f"{role}.safetensors")
            if not os.path.exists(path):
                with open(path + ".partial", "wb") as handle:
                    handle.write(blob)
                os.replace(path + ".partial", path)
            data[f"{role}_file"] = path
        result = RunResult(**data)
        results.append(result)
        logger.info("run %s finished (%d/%d)", result.run_id, len(results), len(runs))
        if on_run_done:
            on_run_done(result)

    if backend == "local":
        context = multiprocessing.get_context("spawn")
        with concurrent.futures.ProcessPoolExecutor(max_workers=count, mp_context=context) as pool:
            futures = [pool.submit(_job, *job, progress) for job in jobs]
            for future in concurrent.futures.as_completed(futures):
                done(future.result())
    else:
        try:
            import ray
        except ImportError as err:
            raise ValueError("backend 'ray' needs the distributed extra: pip install 'assistive-marl[distributed]'") from err
        started_here = not ray.is_initialized()
        if started_here:
            if address:
                ray.init(address=address)
            else:
                ray.init(num_cpus=count, include_dashboard=False, logging_level=logging.WARNING)
        try:
            remote = ray.remote(num_cpus=1)(_job)
            pending = [remote.remote(*job, False) for job in jobs]
            while pending:
                finished, pending = ray.wait(pending, num_returns=1)
                done(ray.get(finished[0]))
        finally:
            if started_here:
                ray.shutdown()
    order = {run.run_id: i for i, run in enumerate(runs)}
    results.sort(key=lambda r: order[r.run_id])
    return write_archive(out, spec, results, overwrite=overwrite)
