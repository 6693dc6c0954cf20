"""Build a population archive: run every co-optimization job of a spec, then assemble the archive.

Jobs are independent; they run on the one job runner (:mod:`learners.rl.jobs`: ``spawn`` worker
processes here, or Ray tasks, ``ray.init()`` on this machine or ``ray.init(address=...)`` to join a
cluster, longest first). Each job works in
``<out>.runs/<run_id>/``; a job killed half-way resumes from its checkpoint when ``populate`` is run
again, and finished jobs are not run twice. The archive at ``<out>`` appears only when every job
has finished (atomically, see :mod:`populations.archive`).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
from typing import Any, Callable, Sequence

from assistive_marl.files import STAGING_MARK, remove_orphans, write_atomic, write_json_atomic
from assistive_marl.locks import directory_lock
from assistive_marl.vector import SCENE_BUDGET_VARIABLE
from learners.rl.jobs import BACKENDS, Job, JobKey, run_jobs
from learners.rl.resources import check_workers_fit
from populations.archive import DONE_FILE, RunResult, write_archive
from populations.specs import PopulationSpec, RunSpec

__all__ = ["build_population", "build_populations", "write_build_report", "BACKENDS"]

logger = logging.getLogger(__name__)


def _coopt_job(run_dir: str, spec_data: dict[str, Any], run_data: dict[str, Any], progress: bool) -> dict[str, Any]:
    """One co-optimization run, in a worker process or Ray task (arguments and result are plain data;
    its files travel back with it, see :mod:`learners.rl.jobs`)."""
    from populations.coopt import run_coopt  # imported in the worker: torch starts there

    spec = PopulationSpec.from_dict(spec_data)
    return dict(run_coopt(spec, RunSpec(**run_data), run_dir, progress=progress).__dict__)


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
    return build_populations([(spec, out)], backend=backend, workers=workers, address=address, overwrite=overwrite,
                             on_run_done=on_run_done)[0]


def build_populations(
    targets: Sequence[tuple[PopulationSpec, str]],
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    overwrite: bool = False,
    on_run_done: Callable[[RunResult], None] | None = None,
) -> list[str]:
    """Several archives at once: every co-optimization run of every spec is one job of one pool, so
    a spec with one run does not leave the other workers idle. Returns the archives' paths."""
    if backend not in BACKENDS:  # refused before any run directory is claimed (run_jobs checks them too)
        raise ValueError(f"backend: expected one of {list(BACKENDS)}, got {backend!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers: expected a positive int, got {workers!r}")
    if address is not None and backend != "ray":
        raise ValueError("address: only with backend='ray'")
    if backend == "local" and workers is not None:
        check_workers_fit(workers)
    if os.environ.get(SCENE_BUDGET_VARIABLE):  # a budget asked for (--max-scenes): co-optimization cannot play under it
        from learners.rollout import scene_budget

        budget = scene_budget()
        for spec, _ in targets:
            if spec.coopt.num_envs > budget:
                raise ValueError(f"max-scenes: expected at least {spec.name!r}'s coopt.num_envs, {spec.coopt.num_envs} "
                                 f"(co-optimization steps all its scenes together, and its humans depend on that count), got {budget}")
    outs = [os.path.abspath(out) for _, out in targets]
    for out in outs:
        if os.path.exists(out) and not overwrite:
            raise ValueError(f"{out}: already exists (choose another --out or remove it)")
    with contextlib.ExitStack() as locks:  # one writer per archive (and its run directories)
        for out in outs:
            locks.enter_context(directory_lock(out, "populate"))
        for out in outs:  # what an interrupted build of it left: partial files, staging folders
            removed = remove_orphans(out + ".runs") if os.path.isdir(out + ".runs") else []
            for name in os.listdir(os.path.dirname(out)):
                if name.startswith(os.path.basename(out) + STAGING_MARK):
                    shutil.rmtree(os.path.join(os.path.dirname(out), name), ignore_errors=True)
                    removed.append(name)
            for orphan in removed:
                logger.info("removed %s, left by an interrupted write", orphan)
        return _build_locked(targets, outs, backend, workers, address, overwrite, on_run_done)


def _build_locked(targets: Sequence[tuple[PopulationSpec, str]], outs: list[str], backend: str, workers: int | None,
                  address: str | None, overwrite: bool, on_run_done: Callable[[RunResult], None] | None) -> list[str]:
    alone = sum(len(spec.runs()) for spec, _ in targets) == 1  # one job: its own progress bar; several: one bar over the runs
    jobs, owner = [], {}
    for index, ((spec, _), out) in enumerate(zip(targets, outs)):
        for run in spec.runs():
            run_dir = os.path.join(out + ".runs", run.run_id)
            _claim_run_dir(run_dir, spec.to_dict(), overwrite)
            jobs.append(Job(JobKey(spec.name, run.run_id, run.seed), _coopt_job, run_dir,
                            args=(spec.to_dict(), run.__dict__, alone), result=DONE_FILE,
                            cost=spec.coopt.iterations * spec.coopt.num_envs))  # frames
            owner[jobs[-1].key] = index
    count = workers or min(len(jobs), os.cpu_count() or 1)
    by_key = {job.key: job for job in jobs}
    results: list[list[RunResult]] = [[] for _ in targets]

    def done(key: JobKey, data: dict[str, Any]) -> None:
        data = dict(data)
        for role in ("human", "robot"):  # here, not on the node that ran it
            data[f"{role}_file"] = os.path.join(by_key[key].output, f"{role}.safetensors")
        result = RunResult(**data)
        results[owner[key]].append(result)
        logger.info("run %s of %s finished", result.run_id, targets[owner[key]][0].name)
        if on_run_done:
            on_run_done(result)

    run_jobs(jobs, count, "co-optimization runs", backend=backend, address=address, on_result=done, progress=not alone)
    paths = []
    for (spec, _), out, runs in zip(targets, outs, results):
        position = {run.run_id: i for i, run in enumerate(spec.runs())}
        runs.sort(key=lambda r: position[r.run_id])
        path = write_archive(out, spec, runs, overwrite=overwrite)
        write_build_report(path)
        paths.append(path)
    return paths


#: beside each run's files: the spec it was built from, so that a changed spec never reuses its runs
RUN_SPEC_FILE = "spec.json"


def _claim_run_dir(run_dir: str, spec: dict[str, Any], overwrite: bool) -> None:
    """A run directory left by an earlier invocation is resumed only if it was built from the same spec:
    a run of another budget or set of conditions is removed with ``overwrite``, else refused."""
    path = os.path.join(run_dir, RUN_SPEC_FILE)
    wanted = json.loads(json.dumps(spec))  # as it reads back from JSON (tuples as lists)
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as handle:
            found = json.load(handle)
        try:  # as this version writes it (a spec written before a knob existed has its default)
            found = json.loads(json.dumps(PopulationSpec.from_dict(found).to_dict()))
        except (TypeError, ValueError, KeyError):
            pass
        if found != wanted:
            changed = sorted(k for k in set(found) | set(wanted) if found.get(k) != wanted.get(k))
            if not overwrite:
                raise ValueError(f"{run_dir}: a run built from another spec (differs in {changed}); "
                                 "remove it or pass --overwrite to rebuild it")
            shutil.rmtree(run_dir)
    os.makedirs(run_dir, exist_ok=True)
    if not os.path.isfile(path):
        write_json_atomic(path, wanted)


def write_build_report(archive: str) -> dict[str, Any]:
    """``report.json`` and ``report.md`` beside the manifest: the probe's figures (how informative the
    humans are, the experts' and the zero robot's return per split). Derived data, not hashed: the
    archive loads without it, and ``assistive-marl probe`` recomputes it."""
    from populations.archive import Population
    from populations.probe import probe_population, probe_table

    report = probe_population(Population.load(archive))
    for name, text in (("report.json", json.dumps(report, indent=2)),
                       ("report.md", f"# Build report: {report['population']} ({report['env_id']})\n\n{probe_table(report)}\n")):
        write_atomic(os.path.join(archive, name), text)
    return report
