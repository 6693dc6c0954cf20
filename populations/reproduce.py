"""The main job: build the populations, train every learner over seeds, evaluate IND / OOD, report.

``run_preset(preset, out)`` writes into one results directory:

- ``populations/<spec>/``: the population archives, each with its build report (``report.md``:
  how informative the humans are, the experts' and the zero robot's return per split);
- ``runs/<spec>/<learner>-s<seed>/``: training logs (``log.csv``), checkpoints,
  ``learning_curve.png`` and ``evaluation.json`` (per-member returns and task metric);
- ``results.csv`` and ``results.md``: per (spec, robot, split) the normalized reward and the env's
  task metric, mean +- sample std over seeds, with the references beside the learners (the zero
  robot, the env's goal-blind scripted robot, the oracle = each member's expert) and, for every
  pair of learners, the difference of their means with the pooled std; ``results.png``: a bar
  chart in the style of the paper's figure; ``timing.json``: wall time of each stage, summed over
  every invocation that worked on the directory (a rerun that only redraws the tables adds seconds).

Every training job (spec, learner, seed) is independent: it trains, evaluates and, for PALM, adapts
to each OOD human, in a worker process of its own (``workers``; ``spawn``, one torch thread each),
and writes its ``evaluation.json`` atomically. A killed ``reproduce`` run again skips the finished
jobs and resumes the others from their checkpoints; seeded jobs give the same numbers whatever
the order or the number of workers.

Presets (:data:`PRESETS`): ``quick`` (the README's default: reacher v1 and itch D1, PALM with and
without adaptation, RNN and MLP, 3 seeds), ``smoke`` (seconds; for tests) and ``paper`` (the seed's
scale: 200 iterations of 19,200 transitions, 30 passes, lr 5e-5; days on one machine, see
docs/reproduction.md).
"""

from __future__ import annotations

import concurrent.futures
import csv
import dataclasses
import itertools
import json
import logging
import multiprocessing
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from learners.base import get_learner, make_config
from learners.evaluation import EXPERT, REFERENCES, SCRIPTED, ZERO, member_evaluation, normalized_rewards

__all__ = ["Preset", "PRESETS", "run_preset", "summarize"]

logger = logging.getLogger(__name__)
ADAPTED = "palm+adapt"


@dataclass(frozen=True)
class Preset:
    specs: tuple[str, ...]  #: population specs to build and evaluate on
    learners: tuple[str, ...] = ("palm", "rnn", "mlp")  #: learners trained per spec (references are added)
    seeds: tuple[int, ...] = (0, 1, 2)  #: training seeds per learner
    learner_config: dict[str, Any] = field(default_factory=dict)  #: overrides of every learner's config
    spec_learner_config: dict[str, dict[str, Any]] = field(default_factory=dict)  #: per-spec overrides on top
    eval_episodes: int = 2  #: evaluation episodes per member
    adapt_members: int | None = None  #: OOD members adapted to per seed (None: all)
    population_overrides: dict[str, Any] = field(default_factory=dict)  #: changes to every spec's co-opt budget
    spec_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)  #: per-spec field changes (e.g. seeds)


PRESETS = {
    "quick": Preset(  # 60 iterations: the learning curves of a 100-iteration run had flattened by 30-60
        specs=("reacher", "itch-d1"),
        learner_config={"iterations": 60, "num_envs": 32, "epochs": 4, "minibatches": 8, "checkpoint_every": 20},
        spec_overrides={"reacher": {"seeds": (0,)}},
    ),
    "smoke": Preset(  # for tests: the tiny itch population, a few iterations, one seed
        specs=("itch-mini",),
        seeds=(0,),
        learner_config={"iterations": 2, "num_envs": 4, "epochs": 1, "minibatches": 2, "checkpoint_every": 1,
                        "adapt_episodes": 2},
        eval_episodes=1,
        adapt_members=1,
    ),
    "paper": Preset(
        specs=("reacher", "itch-d1", "itch-d2", "itch-d3"),
        learner_config={"iterations": 200, "num_envs": 192, "epochs": 30, "minibatches": 20, "lr": 5e-5,
                        "checkpoint_every": 10},
        eval_episodes=5,
    ),
}


def preset_spec(preset: Preset, name: str):
    """The spec ``name`` as the preset changes it."""
    from populations.specs import load_spec

    spec = load_spec(name)
    if preset.population_overrides:
        spec = dataclasses.replace(spec, coopt=dataclasses.replace(spec.coopt, **preset.population_overrides))
    if name in preset.spec_overrides:
        spec = dataclasses.replace(spec, **preset.spec_overrides[name])
    return spec


def _write_json(path: str, data: Any) -> None:
    with open(path + ".partial", "w", encoding="utf-8") as handle:
        json.dump(data, handle, indent=2)
    os.replace(path + ".partial", path)


def _scores(evaluation) -> dict[str, Any]:
    return {"returns": evaluation.returns.tolist(), "metric": evaluation.metric.tolist(), "metric_name": evaluation.metric_name}


def _reference_job(archive: str, reference: str, episodes: int, path: str) -> dict[str, Any]:
    """One reference robot on every member of both splits (evaluation seed 0)."""
    from populations.archive import Population

    if os.path.isfile(path):
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    population = Population.load(archive)
    out = {split: _scores(member_evaluation(population, population.members(split), reference, episodes))
           for split in ("train", "test")}
    _write_json(path, out)
    return out


def _learner_job(archive: str, name: str, config: dict[str, Any], run_dir: str, episodes: int,
                 adapt_members: int | None) -> dict[str, Any]:
    """Train (or resume) one learner, evaluate it on both splits and, for PALM, adapted to each OOD human."""
    import torch

    from learners.builtin import load_trained, select_adaptation_lr
    from populations.archive import Population

    path = os.path.join(run_dir, "evaluation.json")
    if os.path.isfile(path):
        with open(path, encoding="utf-8") as handle:
            return json.load(handle)
    torch.set_num_threads(1)
    population = Population.load(archive)
    learner = get_learner(name)(make_config(name, config))
    seed = learner.config.seed
    learner.train(population, run_dir)
    policy = load_trained(run_dir)
    write_learning_curve(run_dir)
    out: dict[str, Any] = {split: _scores(member_evaluation(population, population.members(split), policy, episodes, seed=seed))
                           for split in ("train", "test")}
    if name == "palm":
        # the adaptation learning rate is chosen on train humans only, then used on the test ones
        choice = select_adaptation_lr(policy, population, learner.config, members=2)
        learner.config = dataclasses.replace(learner.config, adapt_lr=choice["lr"])
        members = population.members("test")[:adapt_members] if adapt_members else population.members("test")
        adapted = [member_evaluation(population, [m], learner.adapt(policy, population, m), episodes, seed=seed) for m in members]
        out["adapted"] = {"returns": [float(a.returns[0]) for a in adapted], "metric": [float(a.metric[0]) for a in adapted],
                          "metric_name": adapted[0].metric_name}
        out["adaptation_lr"] = choice
    _write_json(path, out)
    return out


def _run_jobs(jobs: list[tuple[str, Any, tuple]], workers: int, desc: str) -> dict[str, Any]:
    """Run (key, function, args) jobs on a spawn process pool (inline with one worker); results by key."""
    results: dict[str, Any] = {}
    bar = tqdm(total=len(jobs), desc=desc, unit="job")
    start = time.perf_counter()

    def finished(key: str, value: Any) -> None:
        results[key] = value
        bar.update(1)
        left = len(jobs) - len(results)
        rate = (time.perf_counter() - start) / max(1, len(results))
        bar.set_postfix(running=min(workers, left), left=left, eta=f"{rate * left / max(1, min(workers, left or 1)) / 60:.1f}min")

    if workers <= 1:
        for key, function, args in jobs:
            finished(key, function(*args))
    else:
        with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            futures = {pool.submit(function, *args): key for key, function, args in jobs}
            for future in concurrent.futures.as_completed(futures):
                finished(futures[future], future.result())
    bar.close()
    return results


def run_preset(preset_name: str, out: str, *, backend: str = "local", workers: int | None = None,
               learners: tuple[str, ...] | None = None) -> dict[str, Any]:
    if preset_name not in PRESETS:
        raise ValueError(f"preset: expected one of {sorted(PRESETS)}, got {preset_name!r}")
    from populations.build import build_populations

    preset = PRESETS[preset_name]
    names = tuple(learners or preset.learners)
    for name in names:
        get_learner(name)  # a clear error for an unknown learner before any work
    workers = workers or os.cpu_count() or 1
    os.makedirs(out, exist_ok=True)
    timing: dict[str, float] = {}

    t0 = time.perf_counter()
    archives = {s: os.path.abspath(os.path.join(out, "populations", s)) for s in preset.specs}
    missing = [(preset_spec(preset, s), archives[s]) for s in preset.specs if not os.path.isfile(os.path.join(archives[s], "manifest.json"))]
    if missing:
        build_populations(missing, backend=backend, workers=workers, overwrite=True)
    timing["populations"] = time.perf_counter() - t0

    import assistive_marl
    from populations.archive import Population

    jobs: list[tuple[str, Any, tuple]] = []
    for spec_name, archive in archives.items():
        env_class = assistive_marl.spec(Population.load(archive).env_id).load()
        references = [r for r in REFERENCES if r != SCRIPTED or env_class.goal_blind_reference]
        for reference in references:
            path = os.path.join(out, "populations", f"{spec_name}.{reference}.json")
            jobs.append((f"{spec_name}|{reference}|-", _reference_job, (archive, reference, preset.eval_episodes, path)))
        for name, seed in itertools.product(names, preset.seeds):
            accepted = {f.name for f in dataclasses.fields(get_learner(name).config_class)}
            merged = {**preset.learner_config, **preset.spec_learner_config.get(spec_name, {})}
            config = {**{k: v for k, v in merged.items() if k in accepted}, "seed": seed}
            run_dir = os.path.join(out, "runs", spec_name, f"{name}-s{seed}")
            jobs.append((f"{spec_name}|{name}|{seed}", _learner_job,
                         (archive, name, config, run_dir, preset.eval_episodes, preset.adapt_members)))
    t0 = time.perf_counter()
    results = _run_jobs(jobs, workers, "train + evaluate")
    timing["training and evaluation"] = time.perf_counter() - t0
    rows, differences = summarize(results)
    timing_path = os.path.join(out, "timing.json")
    if os.path.isfile(timing_path):  # wall time summed over every invocation that worked on this directory
        with open(timing_path, encoding="utf-8") as handle:
            earlier = json.load(handle)
        timing = {k: timing.get(k, 0.0) + float(earlier.get(k, 0.0)) for k in {**earlier, **timing}}
    reports = {}
    for spec_name, archive in archives.items():
        if os.path.isfile(os.path.join(archive, "report.md")):
            with open(os.path.join(archive, "report.md"), encoding="utf-8") as handle:
                reports[spec_name] = handle.read()
    write_results(out, rows, differences, timing, preset_name, reports, workers)
    return {"rows": rows, "differences": differences, "timing": timing}


def _std(values: list[float]) -> float:
    return float(np.std(values, ddof=1)) if len(values) > 1 else 0.0


def summarize(results: dict[str, Any]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Rows per (spec, robot, split) with normalized reward and task metric over seeds; and the
    difference of every pair of learners' means with the pooled std, per spec and split."""
    per_seed: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    metric_names: dict[str, str] = {}
    by_spec: dict[str, dict[str, Any]] = {}
    for key, value in results.items():
        spec, robot, _ = key.split("|")
        by_spec.setdefault(spec, {})[key] = value
    for spec, entries in by_spec.items():
        zero, expert = entries[f"{spec}|{ZERO}|-"], entries[f"{spec}|{EXPERT}|-"]
        for key, value in sorted(entries.items()):
            _, robot, _ = key.split("|")
            for split, source, label in (("train", "train", robot), ("test", "test", robot), ("test", "adapted", ADAPTED)):
                if source not in value:
                    continue
                learned = np.array(value[source]["returns"])
                n = len(learned)
                floor, top = np.array(zero[split]["returns"][:n]), np.array(expert[split]["returns"][:n])
                score, _ = normalized_rewards(learned, floor, top)
                pooled = float((learned.mean() - floor.mean()) / (top.mean() - floor.mean()))
                per_seed.setdefault((spec, label, split), []).append((score, float(np.mean(value[source]["metric"])), pooled))
                metric_names[spec] = value[source]["metric_name"]
    rows = []
    for (spec, robot, split), values in per_seed.items():
        scores, metrics, pooled = ([v[k] for v in values] for k in range(3))
        rows.append({"spec": spec, "robot": robot, "kind": "reference" if robot in REFERENCES else "learner",
                     "split": "IND" if split == "train" else "OOD", "mean": float(np.mean(scores)), "std": _std(scores),
                     "seeds": len(scores), "metric": metric_names[spec], "metric_mean": float(np.mean(metrics)),
                     "metric_std": _std(metrics), "pooled_mean": float(np.mean(pooled)), "pooled_std": _std(pooled),
                     "per_seed": [round(s, 4) for s in scores]})
    differences = []
    learners = [r for r in rows if r["kind"] == "learner"]
    for measure, key in (("normalized reward", ""), ("normalized mean return", "pooled_")):
        for a, b in itertools.permutations(learners, 2):
            if a["spec"] == b["spec"] and a["split"] == b["split"] and (a[key + "mean"], a["robot"]) > (b[key + "mean"], b["robot"]):
                spread = float(np.sqrt((a[key + "std"] ** 2 + b[key + "std"] ** 2) / 2))
                gap = a[key + "mean"] - b[key + "mean"]
                differences.append({"spec": a["spec"], "split": a["split"], "measure": measure, "better": a["robot"],
                                    "worse": b["robot"], "difference": gap, "pooled_std": spread,
                                    "in_pooled_stds": gap / spread if spread > 0 else float("inf")})
    return rows, differences


ORDER = ["palm", ADAPTED, "rnn", "mlp"]


def _ordered(names: set[str]) -> list[str]:
    learners = sorted((n for n in names if n not in REFERENCES), key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n))
    return learners + [r for r in (ZERO, SCRIPTED, EXPERT) if r in names]


def write_results(out: str, rows: list[dict[str, Any]], differences: list[dict[str, Any]], timing: dict[str, float],
                  preset_name: str, reports: dict[str, str], workers: int) -> None:
    with open(os.path.join(out, "results.csv"), "w", newline="", encoding="utf-8") as handle:
        fields = ["spec", "robot", "kind", "split", "mean", "std", "seeds", "metric", "metric_mean", "metric_std",
                  "pooled_mean", "pooled_std", "per_seed"]
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    label = {EXPERT: "oracle (expert)", SCRIPTED: "goal-blind scripted", ZERO: "zero robot"}
    lines = [f"# Results: preset {preset_name}", "",
             "Per population: the normalized reward (mean over members of (R - R_zero) / (R_expert - R_zero)), "
             "the normalized mean return ((mean R - mean R_zero) / (mean R_expert - mean R_zero) over the split's "
             "members: not swayed by members whose expert barely beats the zero robot) and the task's own metric; "
             "mean +- sample std over seeds (references: one deterministic evaluation).", ""]
    for spec in sorted({r["spec"] for r in rows}):
        metric = next(r["metric"] for r in rows if r["spec"] == spec)
        lines += [f"## {spec}", "", f"| robot | IND normalized | OOD normalized | IND norm. mean return | OOD norm. mean return "
                  f"| IND {metric} | OOD {metric} |", "|---|---|---|---|---|---|---|"]
        for robot in _ordered({r["robot"] for r in rows if r["spec"] == spec}):
            cells = {r["split"]: r for r in rows if r["spec"] == spec and r["robot"] == robot}
            def show(split: str, key: str) -> str:
                r = cells.get(split)
                if r is None:
                    return "-"
                return f"{r[key + 'mean']:.2f} +- {r[key + 'std']:.2f}" if r["seeds"] > 1 else f"{r[key + 'mean']:.2f}"
            lines.append(f"| {label.get(robot, robot)} | {show('IND', '')} | {show('OOD', '')} | {show('IND', 'pooled_')} | "
                         f"{show('OOD', 'pooled_')} | {show('IND', 'metric_')} | {show('OOD', 'metric_')} |")
        lines += ["", "Differences between learners (better - worse), with the pooled std of the two, sqrt((s_a^2 + s_b^2) / 2):", "",
                  "| measure | split | better | worse | difference | pooled std | in pooled stds |", "|---|---|---|---|---|---|---|"]
        for d in sorted((d for d in differences if d["spec"] == spec), key=lambda d: (d["measure"], d["split"], -d["difference"])):
            lines.append(f"| {d['measure']} | {d['split']} | {d['better']} | {d['worse']} | {d['difference']:.3f} | "
                         f"{d['pooled_std']:.3f} | {d['in_pooled_stds']:.1f} |")
        if spec in reports:
            lines += ["", "The population's build report:", "", reports[spec].split("\n", 2)[-1].strip()]
        lines.append("")
    lines += [f"Wall time, summed over the invocations that worked on this directory: {sum(timing.values()) / 60:.1f} min with {workers} workers "
              f"({', '.join(f'{k} {v / 60:.1f} min' for k, v in timing.items())}).", ""]
    with open(os.path.join(out, "results.md"), "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines))
    _write_json(os.path.join(out, "timing.json"), timing)
    _write_json(os.path.join(out, "differences.json"), differences)
    write_bar_chart(os.path.join(out, "results.png"), rows)


def write_bar_chart(path: str, rows: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    specs = sorted({r["spec"] for r in rows})
    fig, axes = plt.subplots(1, len(specs), figsize=(6 * len(specs), 3.4), squeeze=False)
    for ax, spec in zip(axes[0], specs):
        order = _ordered({r["robot"] for r in rows if r["spec"] == spec})
        for offset, split in ((-0.2, "IND"), (0.2, "OOD")):
            picked = [next((r for r in rows if r["spec"] == spec and r["robot"] == n and r["split"] == split), None) for n in order]
            xs = [i + offset for i, r in enumerate(picked) if r]
            ax.bar(xs, [r["mean"] for r in picked if r], 0.4, yerr=[r["std"] for r in picked if r], label=split, capsize=3)
        ax.set_xticks(range(len(order)), order, rotation=20)
        ax.set_title(spec)
        ax.set_ylabel("normalized reward")
        ax.axhline(0, color="black", linewidth=0.5)
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_learning_curve(run_dir: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(os.path.join(run_dir, "log.csv"), encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle))
    its = [int(r["iteration"]) for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(its, [float(r["return"]) for r in rows], label="episode return")
    ax.set_xlabel("iteration")
    ax.set_ylabel("return")
    if rows and "loss_pred" in rows[0]:
        twin = ax.twinx()
        twin.plot(its, [float(r["loss_pred"]) for r in rows], color="tab:orange", label="L_pred")
        twin.set_ylabel("L_pred")
    ax.set_title(os.path.basename(run_dir))
    fig.tight_layout()
    fig.savefig(os.path.join(run_dir, "learning_curve.png"), dpi=100)
    plt.close(fig)
