"""The main job: build the populations, train every learner over seeds, evaluate IND / OOD, report.

``run_preset(preset, out)`` writes into one results directory:

- ``populations/<spec>/``: the population archives, each with its build report (``report.md``:
  how informative the humans are, the experts' and the zero robot's return per split);
- ``runs/<spec>/<learner>-s<seed>/``: training logs (``log.csv``), checkpoints,
  ``learning_curve.png`` and ``evaluation.json`` (per-member returns and task metric);
- ``runs/<spec>/<learner>-s<first seed>/latents.png`` and ``latents.json`` for learners with a latent
  (:mod:`experiments.latents`: the latent's 2-D projection coloured by the task, and its decoding R^2
  on test members);
- ``results.csv`` and ``results.md``: per (spec, robot, split) the normalized reward and the env's
  task metric, mean +- sample std over seeds, with the references beside the learners (the zero
  robot, the env's goal-blind scripted robot, the oracle = each member's expert) and, for every
  pair of learners, the difference of their means with the pooled std; ``results.png``: a bar
  chart in the style of the paper's figure; ``timing.json``: wall time of each stage, per invocation
  that worked on the directory and summed over them (:mod:`experiments.timing`; a rerun that only
  redraws the tables adds nothing), rewritten as each job finishes, so a killed invocation counts up
  to its last finished job.

Every training job (spec, learner, seed) is independent: it trains, evaluates and, for PALM, adapts
to each OOD human, in a worker process of its own (``workers``; ``spawn``, one torch thread each) or
a Ray task (``backend="ray"``, ``address`` of a cluster; no shared disk: :mod:`learners.rl.jobs`),
and writes its ``evaluation.json`` atomically. A killed ``reproduce`` run again skips the finished
jobs and resumes the others from their checkpoints; seeded jobs give the same numbers whatever
the order or the number of workers.

A job runs the one evaluation protocol (:func:`learners.evaluation.evaluate_learner`, as ``eval``
does): both splits, and for a learner that adapts (PALM) its settings chosen on train humans and one
adapted policy per OOD human (the ``<name>+adapt`` rows). Presets are in :mod:`experiments.presets`,
the table in :mod:`experiments.tables`, the figures in :mod:`experiments.charts`.
"""

from __future__ import annotations

import dataclasses
import glob
import itertools
import json
import logging
import os
import time
from typing import Any

import numpy as np

from assistive_marl.files import remove_orphans, sync_tree, write_json_atomic
from assistive_marl.locks import directory_lock
from experiments.charts import write_bar_chart, write_learning_curve
from experiments.presets import (PRESETS, Preset, base_spec, draw_index, extra_populations, learner_of, partner_populations,
                                 person_population, population_spec, preset_learners, preset_populations, preset_specs)
from experiments.tables import adaptation_gains, job_machines, summarize, write_json, write_results
from experiments.timing import PEAK_PREFIX, Invocation, timing_totals
from learners.adapters import make_adapter
from learners.api import get_learner, load_policy, make_config
from learners.evaluation import evaluate_learner, evaluate_people, evaluate_reference
from learners.mixed_draws import PopulationUnion
from learners.references import EXPERT, REFERENCES, SCRIPTED, ZERO
from learners.rl.checkpoint import CHECKPOINT_DIR, latest_pointer
from learners.rl.jobs import Job, JobKey, run_jobs
from learners.rl.logger import read_log, rows_seconds
from learners.rl.resources import PeakMemory, check_workers_fit, machine_record

__all__ = ["run_preset"]

logger = logging.getLogger(__name__)

EVALUATION = "evaluation.json"  #: in a run directory: the job's evaluation, written last (so the job is done)


def reference_path(out: str, spec_name: str, reference: str) -> str:
    """Where a results directory keeps a reference robot's evaluation on a population."""
    return os.path.join(out, "populations", f"{spec_name}.{reference}.json")


def run_path(out: str, spec_name: str, label: str, seed: int | str) -> str:
    """Where a results directory keeps the run of row ``label`` with ``seed`` on a population."""
    return os.path.join(out, "runs", spec_name, f"{label}-s{seed}")


def learner_runs(out: str, spec_name: str, label: str) -> list[str]:
    """The finished or running runs of row ``label`` on a population, every seed, sorted."""
    return sorted(glob.glob(run_path(out, spec_name, label, "*")))


def reference_returns(out: str, spec_name: str, split: str) -> dict[str, np.ndarray]:
    """The zero and expert robots' returns per member of ``split`` (``"train"`` or ``"test"``), as the
    pipeline wrote them: what a normalized score of a learner on those members is measured against."""
    returns = {}
    for name in (ZERO, EXPERT):
        with open(reference_path(out, spec_name, name), encoding="utf-8") as handle:
            returns[name] = np.asarray(json.load(handle)[split]["returns"], dtype=float)
    return returns


def _reference_job(archive: str, path: str, reference: str, episodes: int) -> dict[str, Any]:
    """One reference robot on every member of both splits (evaluation seed 0)."""
    from populations.archive import Population

    with PeakMemory() as peak:
        out = evaluate_reference(Population.load(archive), reference, episodes)
    write_json_atomic(path, {**out, **peak.record()}, fsync=True)
    return out


def resumed_steps(run_dir: str) -> tuple[int, dict[str, int]]:
    """The checkpoint step a job resumes from (0: fresh), and those of the runs a composite learner keeps
    in its sub-folders at any depth (the gate's members, ``conv-gate``'s ``members/k``: folder relative to
    ``run_dir`` -> step, only those with a checkpoint)."""
    latest = latest_pointer(os.path.join(run_dir, CHECKPOINT_DIR))
    members = {}
    for here, folders, _ in sorted(os.walk(run_dir)):
        if here != run_dir and CHECKPOINT_DIR in folders:
            pointer = latest_pointer(os.path.join(here, CHECKPOINT_DIR))
            if pointer is not None:
                members[os.path.relpath(here, run_dir)] = int(pointer["step"])
    return (0 if latest is None else int(latest["step"])), members


def training_seconds(run_dir: str) -> float:
    """A job's training time over every invocation: its training log's and its second phase's (RMA's
    ``adapter_log.csv``), and those of the runs a composite learner keeps in its sub-folders at any depth
    (the gate's two members and its classifier; ``conv-gate``'s members, a member copied from another job's
    run with that run's time: the robot's cost). A log copied with a finished training
    (:func:`~learners.trainer.copy_training`: the members that share phase 1) has the same rows as its
    source and counts once: its steps ran once. Each log is read once."""
    logs = sorted(glob.glob(os.path.join(glob.escape(run_dir), "**", "log.csv"), recursive=True)
                  + glob.glob(os.path.join(glob.escape(run_dir), "**", "adapter_log.csv"), recursive=True))
    distinct = {repr(rows): rows for rows in map(read_log, logs)}
    return sum(rows_seconds(rows) for rows in distinct.values())


def _learner_job(archive: str, run_dir: str, name: str, config: dict[str, Any], episodes: int,
                 adapt_members: int | None, adapters: dict[str, dict[str, Any]], progress: bool = True,
                 person_archive: str | None = None, person_draw: str | None = None,
                 partner_archives: tuple[str, ...] = ()) -> dict[str, Any]:
    """Train (or resume) one learner, load it from its run directory, and run the evaluation protocol
    with the preset's ``adapters`` (name -> settings; those that apply to the policy run) (``progress``:
    the training run's own bar, for a job run alone). With ``person_archive`` (another
    population draw, named ``person_draw``), also on its humans: ``person`` (its train split: new
    people at trained task values) and ``person_test`` (its test split: new people at held-out values).
    With ``partner_archives`` (other draws), it trains with their humans too and is evaluated on ``archive``'s."""
    import torch

    from learners.rl.job_progress import run_bars
    from populations.archive import Population

    torch.set_num_threads(1)
    started = time.perf_counter()
    resumed_from, resumed_members = resumed_steps(run_dir)  # what earlier invocations trained (none: fresh)
    with PeakMemory() as peak:  # this job's peak resident memory, training and evaluation (what the scene budget bounds)
        population = Population.load(archive)
        partners = PopulationUnion([population, *map(Population.load, partner_archives)]) if partner_archives else population
        learner = get_learner(name)(make_config(name, config))
        with run_bars(progress):
            learner.train(partners, run_dir)
        policy = type(learner).load(run_dir)
        if os.path.isfile(os.path.join(run_dir, "log.csv")):
            write_learning_curve(run_dir)
        evaluated = time.perf_counter()
        plan = [make_adapter(adapter, settings) for adapter, settings in adapters.items()]
        out = evaluate_learner(learner, policy, population, episodes, adapters=plan, adapt_members=adapt_members)
        if person_archive is not None:
            out.update(evaluate_people(policy, Population.load(person_archive), episodes, learner.config.seed, person_draw))
        if learner.privileged:  # a bound that reads the true task, not a robot (its rows' kind in the tables)
            out["privileged"] = True
        if partner_archives:  # which draws' humans it trained with beside its own (archive folders are named by draw)
            out["partner_draws"] = [os.path.basename(os.path.normpath(path)) for path in partner_archives]
    out.update(peak.record())
    # facts of the run, not results: this invocation's time (a resumed job counts from its resume) and the
    # checkpoint it resumed from, the training iterations' time over every invocation (from the log), the
    # evaluation's, and the machine (of this invocation: the steps before resumed_from_step may have run elsewhere)
    if resumed_members:  # a composite learner's members (the gate's) keep their own checkpoints
        out["resumed_members_from_step"] = resumed_members
    out.update({"job_seconds": round(time.perf_counter() - started, 1), "resumed_from_step": resumed_from,
                "train_seconds": round(training_seconds(run_dir), 1),
                "evaluation_seconds": round(time.perf_counter() - evaluated, 1), "machine": machine_record()})
    sync_tree(run_dir)  # everything the evaluation names is on the disk before it says the job is done
    write_json_atomic(os.path.join(run_dir, EVALUATION), out, fsync=True)
    return out


def _learner_job_with_people(archive: str, person_archive: str, run_dir: str, person_draw: str, *args: Any) -> dict[str, Any]:
    """:func:`_learner_job` on ``archive`` that also meets the humans of ``person_archive``, the draw
    ``person_draw`` (a job's inputs come before its output)."""
    return _learner_job(archive, run_dir, *args, person_archive=person_archive, person_draw=person_draw)


def _learner_job_with_partners(archive: str, person_archive: str, *rest: Any) -> dict[str, Any]:
    """:func:`_learner_job_with_people` that trains with the humans of partner draws too: called as
    ``(archive, person_archive, *partner_archives, run_dir, person_draw, *args, count)``, ``args`` those of
    :func:`_learner_job` and ``count`` the number of partner archives (last, so ``args`` may grow)."""
    count = rest[-1]
    partners, run_dir, person_draw, args = rest[:count], rest[count], rest[count + 1], rest[count + 2 : -1]
    return _learner_job(archive, run_dir, *args, person_archive=person_archive, person_draw=person_draw, partner_archives=tuple(partners))


def _peak(results: dict[str, Any]) -> dict[str, float]:
    """The largest peak resident memory of one training / reference job among ``results`` (MB)."""
    peaks = [float(r["peak_rss_mb"]) for r in results.values() if isinstance(r, dict) and "peak_rss_mb" in r]
    return {f"{PEAK_PREFIX} (largest job)": max(peaks)} if peaks else {}


def _latent_figures(archive: str, runs: str, names: tuple[str, ...], seed: int, episodes: int,
                    draw: bool = True) -> dict[str, dict[str, Any]]:
    """``latents.png`` and ``latents.json`` for the first seed's run of every learner with a latent
    (with ``draw`` False, only those already drawn)."""
    from experiments.latents import has_latent, latent_points, latent_report, plot_latents
    from populations.archive import Population

    population = Population.load(archive)
    found = {}
    for name in names:
        run_dir = os.path.join(runs, f"{name}-s{seed}")
        path = os.path.join(run_dir, "latents.json")
        if os.path.isfile(path):
            with open(path, encoding="utf-8") as handle:
                found[name] = json.load(handle)
            continue
        if not draw or not os.path.isfile(os.path.join(run_dir, EVALUATION)):
            continue
        if latest_pointer(os.path.join(run_dir, CHECKPOINT_DIR)) is None:  # exported without its weights
            logger.warning("%s: finished, but its weights are not here (exported with --no-weights?): no latent figure", run_dir)
            continue
        policy = load_policy(run_dir)  # the run's own learner (a variant's label is not a registered name)
        if not has_latent(policy, population):
            continue
        points = latent_points(population, policy, episodes=episodes)
        report = latent_report(points)
        plot_latents(points, population.env_id, os.path.join(run_dir, "latents.png"),
                     f"{name} on {population.spec.name}: test decoding R^2 {report['decoding_r2_test']:.2f}")
        write_json(path, report)
        found[name] = report
    return found


def _job_config(preset: Any, spec_name: str, label: str, seed: int) -> tuple[str, dict[str, Any]]:
    """The registered learner of a preset's row ``label`` and its config overrides on ``spec_name``: the
    preset's budget (the fields the learner has), the spec's changes, the variant's, the seed."""
    name, changes = learner_of(preset, label)
    accepted = {f.name for f in dataclasses.fields(get_learner(name).config_class)}
    merged = {**preset.learner_config, **preset.spec_learner_config.get(spec_name, {})}
    return name, {**{k: v for k, v in merged.items() if k in accepted}, **changes, "seed": seed}


def check_preset_keys(preset: Any) -> None:
    """A ValueError for a key of the preset's budget (or of a spec's changes to it) that no registered
    learner accepts (``_job_config`` gives each learner the keys it has: a budget is shared by presets
    of other learners, so a typo would otherwise vanish), and for an adapter or adapter setting that
    does not exist."""
    from learners.api import list_learners

    accepted = set()
    for name in {*list_learners(), *(learner_of(preset, label)[0] for label in preset_learners(preset))}:
        accepted |= {f.name for f in dataclasses.fields(get_learner(name).config_class)}
    for where, config in (("learner_config", preset.learner_config),
                          *((f"spec_learner_config[{s!r}]", c) for s, c in preset.spec_learner_config.items())):
        unknown = sorted(set(config) - accepted)
        if unknown:
            raise ValueError(f"preset {where}: {unknown} is a field of no learner's config; expected one of {sorted(accepted)}")
    for adapter, settings in preset.adapters.items():  # an unknown adapter or setting: refused by name
        make_adapter(adapter, settings)


def seconds_per_frame(manifest: dict[str, Any]) -> float:
    """The population's co-optimization wall seconds per frame (median over its runs; 1.0 when the
    archive records no timing): how heavy a step of its env is, to order the jobs."""
    rates = sorted(run["stats"]["train_seconds"] / run["stats"]["frames"] for run in manifest["runs"]
                   if run.get("stats", {}).get("train_seconds") and run["stats"].get("frames"))
    return rates[len(rates) // 2] if rates else 1.0


def run_preset(preset_name: str, out: str, *, backend: str = "local", workers: int | None = None,
               learners: tuple[str, ...] | None = None, address: str | None = None, tables_only: bool = False,
               specs: tuple[str, ...] | None = None, build_populations: bool = False,
               draws: tuple[int, ...] | None = None) -> dict[str, Any]:
    """Run (or resume) a preset in ``out``; with ``tables_only``, run nothing and write the tables of the
    jobs finished so far (a running or interrupted directory's snapshot; the latents already drawn).
    ``learners`` / ``specs``: only these of the preset's rows / populations (default all); ``draws``, with a
    preset of draws, only these replicates' jobs (the other draws' populations are still there for the
    people a job meets or trains with).
    ``build_populations``: co-optimize under ``out/populations`` the populations the preset would read
    from the archives it names (``Preset.archives``: the zoo's), from the same specs. A run holds
    ``out``'s lock (:mod:`assistive_marl.locks`: a second run on it is refused) and first removes what
    interrupted writes left there; ``tables_only`` takes no lock. A run of some rows, populations or draws
    writes the tables of every finished job in ``out`` (as ``tables_only`` without them does) and returns
    that report: the directory's tables never show a part of it; ``tables_only`` with them shows that part."""
    if preset_name not in PRESETS:
        raise ValueError(f"preset: expected one of {sorted(PRESETS)}, got {preset_name!r}")
    preset = PRESETS[preset_name]
    if build_populations:
        preset = dataclasses.replace(preset, archives={})
    spec_names = preset_specs(preset, specs)
    if draws is not None:
        if not preset.draws:
            raise ValueError(f"draws: preset {preset_name!r} has no population draws; only a preset of draws (protocol) takes them")
        unknown = sorted(set(draws) - set(preset.seeds))
        if unknown or not draws:
            raise ValueError(f"draws: {unknown or 'none'} not among the preset's; expected some of {list(preset.seeds)}")
    names = tuple(learners or preset_learners(preset))  # row labels: a learner's name, or a variant's label
    check_preset_keys(preset)
    for label, spec_name in itertools.product(names, spec_names):  # an unknown learner or a bad value: refused before any work
        make_config(*_job_config(preset, spec_name, label, preset.seeds[0]))
    if address is not None and backend != "ray":
        raise ValueError(f"address: only with backend 'ray' (got backend {backend!r} and address {address!r})")
    if backend == "local" and workers is not None and not tables_only:
        check_workers_fit(workers)
    if tables_only:  # reads a running directory as it stands: its own writes are the tables, each atomic
        return _run_stages(preset_name, preset, spec_names, names, out, backend, workers, address, tables_only, draws)
    with directory_lock(out, f"reproduce --preset {preset_name}"):
        for orphan in remove_orphans(out):
            logger.info("removed %s, left by an interrupted write", orphan)
        whole = learners is None and specs is None and draws is None
        report = _run_stages(preset_name, preset, spec_names, names, out, backend, workers, address, tables_only, draws,
                             tables=whole)
        if whole:
            return report
        every_row = preset_learners(preset) + tuple(n for n in names if n not in preset_learners(preset))
        return _run_stages(preset_name, preset, preset_specs(preset), every_row, out, backend, workers, address, True, None)


def refused_rows(preset: Preset, names: tuple[str, ...], env_id: str) -> dict[str, str]:
    """The rows of ``names`` whose learner refuses ``env_id``'s people (:meth:`~learners.api.Learner.env_refusal`),
    with why: a preset's run leaves their jobs out on that env's populations."""
    refused = {}
    for label in names:
        reason = get_learner(learner_of(preset, label)[0]).env_refusal(env_id)
        if reason is not None:
            refused[label] = reason
    return refused


def further_draws(preset: Preset, spec_names: tuple[str, ...], names: tuple[str, ...], out: str) -> dict[str, str]:
    """:func:`~experiments.presets.extra_populations` of the rows ``names`` on each spec, less those of the rows its
    env refuses: a draw nobody will train with is not built (bathing's 10 would cost 7.8 core-hours)."""
    extras: dict[str, str] = {}
    for spec_name in spec_names:
        refused = refused_rows(preset, names, population_spec(preset, spec_name).env_id)
        extras.update(extra_populations(preset, (spec_name,), tuple(n for n in names if n not in refused), out))
    return extras


def _run_stages(preset_name: str, preset: Preset, spec_names: tuple[str, ...], names: tuple[str, ...], out: str,
                backend: str, workers: int | None, address: str | None, tables_only: bool,
                draws: tuple[int, ...] | None = None, tables: bool = True) -> dict[str, Any]:
    """:func:`run_preset`'s stages: populations, references and learner jobs, tables, chart (``tables=False``:
    no tables, an empty report; a run of part of a preset leaves them to a tables-only pass over all of it)."""
    from populations.build import build_populations

    workers = workers or os.cpu_count() or 1
    os.makedirs(out, exist_ok=True)
    timing: dict[str, float] = {}  # this invocation's stages
    invocation = Invocation(out, workers)  # the earlier invocations' entries are kept beside this one's

    def record(this: dict[str, float]) -> None:  # as jobs finish: a killed invocation counts to its last job
        if not tables_only:
            invocation.record(this)

    os.makedirs(os.path.join(out, "populations"), exist_ok=True)  # the references' files go there
    t0 = time.perf_counter()
    archives = preset_populations(preset, spec_names, out)  # population name (a spec, or a draw of one) -> archive
    named = {p for p in archives if base_spec(p) in preset.archives and draw_index(p) == 0}  # the preset's own archives
    extras = further_draws(preset, spec_names, names, out)  # further draws only partner rows train with: no jobs
    missing = [(population_spec(preset, p), path) for p, path in {**archives, **extras}.items()
               if p not in named and not os.path.isfile(os.path.join(path, "manifest.json"))]
    for name in sorted(named):  # a named archive that is not there is an error, not a build
        if not os.path.isfile(os.path.join(archives[name], "manifest.json")):
            raise FileNotFoundError(f"preset {preset_name!r}: the archive of {base_spec(name)!r} ({archives[name]}) has no manifest.json")
    every_archive = {**archives, **extras}  # the draws a job meets as new people or trains with, built or not
    if tables_only:  # the populations built so far
        archives = {s: a for s, a in archives.items() if os.path.isfile(os.path.join(a, "manifest.json"))}
    elif missing:
        def run_done(result: Any) -> None:  # as runs finish: the stage's time, and the largest run's memory
            peak = float((getattr(result, "stats", None) or {}).get("peak_rss_mb", 0.0))
            key = f"{PEAK_PREFIX} (largest co-optimization run)"
            timing[key] = max(peak, timing.get(key, 0.0))
            record({**timing, "populations": time.perf_counter() - t0})

        build_populations(missing, backend=backend, workers=workers, address=address, overwrite=True, on_run_done=run_done)
    timing["populations"] = time.perf_counter() - t0
    record(timing)

    import assistive_marl
    from populations.archive import Population

    jobs: list[Job] = []
    alone = backend == "local" and workers <= 1  # a job's own bar would write over the pool's and the others'
    chosen = None if draws is None else {p for p in archives if draw_index(p) in draws}
    # with draws chosen, the populations with jobs: theirs, and the people they meet (for those, the references)
    kept = None if chosen is None else chosen | {person_population(preset, p, draw_index(p)) for p in chosen}
    for spec_name, archive in archives.items():
        if kept is not None and spec_name not in kept:
            continue
        population = Population.load(archive)
        frame_seconds = seconds_per_frame(population.manifest)
        env_class = assistive_marl.spec(population.env_id).load()
        references = [r for r in REFERENCES if r != SCRIPTED or env_class.goal_blind_reference]
        for reference in references:  # first (seconds each, and every row is normalized by them)
            jobs.append(Job(JobKey(spec_name, reference), _reference_job, reference_path(out, spec_name, reference),
                            inputs=(archive,), args=(reference, preset.eval_episodes), cost=float("inf")))
        if chosen is not None and spec_name not in chosen:
            continue  # the people a chosen replicate meets: their references alone (they normalize its OOD-person scores)
        seeds = [draw_index(spec_name)] if preset.draws else preset.seeds  # a draw: its own replicate only
        refused = refused_rows(preset, names, population.env_id)
        for label, reason in refused.items():
            logger.info("%s: no %s jobs (%s)", spec_name, label, reason)
        for label, seed in itertools.product([n for n in names if n not in refused], seeds):
            name, config = _job_config(preset, base_spec(spec_name), label, seed)
            full = make_config(name, config)
            person = person_population(preset, spec_name, seed)
            args = (name, config, preset.eval_episodes, preset.adapt_members, preset.adapters, alone)
            function, inputs = ((_learner_job, (archive,)) if person is None
                                else (_learner_job_with_people, (archive, every_archive[person])))
            job_args = args if person is None else (person, *args)
            if label in preset.partner_draws:
                partners = tuple(every_archive[draw] for draw in partner_populations(preset, spec_name, seed, label))
                function, inputs, job_args = _learner_job_with_partners, (*inputs, *partners), (*job_args, len(partners))
            jobs.append(Job(JobKey(spec_name, label, seed), function, run_path(out, spec_name, label, seed),
                            inputs=inputs, args=job_args,
                            result=EVALUATION,
                            cost=frame_seconds * getattr(full, "iterations", 1) * getattr(full, "num_envs", 1)))
    t0 = time.perf_counter()
    before = sum(job.done() for job in jobs)
    if tables_only:
        logger.info("tables of %d of %d jobs", before, len(jobs))
    elif before:
        logger.info("%d of %d jobs finished before; running the other %d", before, len(jobs), len(jobs) - before)

    so_far: dict[JobKey, Any] = {}

    def on_result(key: JobKey, value: Any) -> None:  # as jobs finish: a killed invocation counts to its last job
        so_far[key] = value
        record({**timing, "training and evaluation": time.perf_counter() - t0, **_peak(so_far)})

    # the jobs finished by an earlier invocation are read, not run: the bar's ETA counts only the jobs that run
    results = run_jobs(jobs, workers, "train + evaluate", backend=backend, address=address, read_only=tables_only,
                       on_result=on_result)
    if tables_only:
        timing = {}
    else:
        timing["training and evaluation"] = time.perf_counter() - t0
        timing.update(_peak(results))
    if not tables:  # the run's own stages are timed; the latents it trained are drawn
        t0 = time.perf_counter()
        _latent_figures_by_spec(preset, archives, out, names, draw=True)
        invocation.record({**timing, "latent figures": time.perf_counter() - t0})
        return {}
    rows, differences = summarize(results)
    reports = {}
    for spec_name, archive in archives.items():  # a spec's draws: each draw's report under its name
        if os.path.isfile(os.path.join(archive, "report.md")):
            with open(os.path.join(archive, "report.md"), encoding="utf-8") as handle:
                text = handle.read()
            base = base_spec(spec_name)
            reports[base] = reports.get(base, "") + (f"\n\n### {spec_name}\n\n" + text.split("\n", 2)[-1].strip()
                                                      if base != spec_name else text)
    t0 = time.perf_counter()
    latents = _latent_figures_by_spec(preset, archives, out, names, draw=not tables_only)
    if not tables_only:
        timing["latent figures"] = time.perf_counter() - t0
    invocations = invocation.record(timing) if not tables_only else invocation.earlier
    timing = timing_totals(invocations)  # wall time summed over every invocation that worked on this directory
    write_results(out, rows, differences, invocations, preset_name, reports, workers, names, latents, adaptation_gains(results),
                  job_machines(results))
    write_bar_chart(os.path.join(out, "results.png"), rows, names)
    return {"rows": rows, "differences": differences, "timing": timing}


def _latent_figures_by_spec(preset: Preset, archives: dict[str, str], out: str, names: tuple[str, ...], draw: bool) -> dict[str, Any]:
    """Each spec's latent figures (with draws: the first replicate's), drawn or, with ``draw=False``, read."""
    latents = {spec_name: _latent_figures(archive, os.path.join(out, "runs", spec_name), names, preset.seeds[0], preset.eval_episodes,
                                          draw=draw)
               for spec_name, archive in archives.items()
               if not preset.draws or draw_index(spec_name) == preset.seeds[0]}
    return {base_spec(p): figures for p, figures in latents.items()}
