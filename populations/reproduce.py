"""The main job: build the populations, train every learner over seeds, evaluate IND / OOD, report.

``run_preset(preset, out)`` writes into one results directory:

- ``populations/<spec>/``: the population archives (skipped when already built);
- ``runs/<spec>/<learner>-s<seed>/``: training logs (``log.csv``), checkpoints and
  ``learning_curve.png`` (return and L_pred per iteration);
- ``results.csv`` and ``results.md``: normalized reward per (spec, learner, split), mean +- std over
  seeds, with PALM with and without test-time adaptation; ``results.png``: a bar chart in the style
  of the paper's figure; ``timing.json``: wall time of each stage.

Presets (:data:`PRESETS`): ``quick`` (the README's default; the reacher population and short
training, about 12 minutes on 2 cores, measured), ``smoke`` (seconds; for tests) and ``paper`` (the seed's scale: itch D1/D2/D3 and the
reacher, 200 iterations of 19,200 transitions, 30 passes, lr 5e-5; days on one machine, see
docs/reproduction.md; ``--backend ray`` spreads the co-optimization runs).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from learners.base import get_learner, make_config
from learners.builtin import load_trained, select_adaptation_lr
from learners.evaluation import EXPERT, ZERO, member_returns, normalized_rewards

__all__ = ["Preset", "PRESETS", "run_preset"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class Preset:
    specs: tuple[str, ...]  #: population specs to build and evaluate on
    learners: tuple[str, ...] = ("palm", "rnn", "mlp")  #: learners trained per spec (the oracle is added)
    seeds: tuple[int, ...] = (0, 1)  #: training seeds per learner
    learner_config: dict[str, Any] = field(default_factory=dict)  #: overrides of every learner's config
    eval_episodes: int = 2  #: evaluation episodes per member
    adapt_members: int | None = None  #: OOD members adapted to per seed (None: all)
    population_overrides: dict[str, Any] = field(default_factory=dict)  #: changes to the specs' budgets


PRESETS = {
    "quick": Preset(
        specs=("reacher",),
        learner_config={"iterations": 100, "num_envs": 32, "epochs": 4, "minibatches": 8, "checkpoint_every": 20},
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
        seeds=(0, 1, 2),
        learner_config={"iterations": 200, "num_envs": 192, "epochs": 30, "minibatches": 20, "lr": 5e-5,
                        "checkpoint_every": 10},
        eval_episodes=5,
    ),
}


def run_preset(preset_name: str, out: str, *, backend: str = "local", workers: int | None = None, progress: bool = True) -> dict[str, Any]:
    if preset_name not in PRESETS:
        raise ValueError(f"preset: expected one of {sorted(PRESETS)}, got {preset_name!r}")
    from populations.archive import Population
    from populations.build import build_population
    from populations.specs import load_spec

    preset = PRESETS[preset_name]
    os.makedirs(out, exist_ok=True)
    timing: dict[str, float] = {}
    selections: dict[str, Any] = {}
    rows: list[dict[str, Any]] = []
    for spec_name in preset.specs:
        t0 = time.perf_counter()
        archive = os.path.join(out, "populations", spec_name)
        if not os.path.isfile(os.path.join(archive, "manifest.json")):
            spec = load_spec(spec_name)
            if preset.population_overrides:
                spec = dataclasses.replace(spec, coopt=dataclasses.replace(spec.coopt, **preset.population_overrides))
            build_population(spec, archive, backend=backend, workers=workers)
        population = Population.load(archive)
        timing[f"population {spec_name}"] = time.perf_counter() - t0
        splits = {s: population.members(s) for s in ("train", "test")}
        baselines = {s: (member_returns(population, m, ZERO, preset.eval_episodes),
                         member_returns(population, m, EXPERT, preset.eval_episodes)) for s, m in splits.items()}
        results: dict[tuple[str, str], list[float]] = {}
        for name in preset.learners:
            for seed in preset.seeds:
                t1 = time.perf_counter()
                run_dir = os.path.join(out, "runs", spec_name, f"{name}-s{seed}")
                accepted = {f.name for f in dataclasses.fields(get_learner(name).config_class)}
                overrides = {k: v for k, v in preset.learner_config.items() if k in accepted}
                config = make_config(name, {**overrides, "seed": seed})
                learner = get_learner(name)(config)
                if not os.path.isfile(os.path.join(run_dir, "done")):
                    learner.train(population, run_dir)
                    open(os.path.join(run_dir, "done"), "w").close()
                policy = load_trained(run_dir)
                write_learning_curve(run_dir)
                for split, members in splits.items():
                    zero, expert = baselines[split]
                    learned = member_returns(population, members, policy, preset.eval_episodes, seed=seed)
                    results.setdefault((name, split), []).append(normalized_rewards(learned, zero, expert)[0])
                if name == "palm":
                    # the adaptation learning rate is chosen on train humans only, then used on the test ones
                    choice = select_adaptation_lr(policy, population, learner.config, members=2)
                    learner.config = dataclasses.replace(learner.config, adapt_lr=choice["lr"])
                    selections[f"{spec_name} palm seed {seed}"] = choice
                    members = splits["test"][: preset.adapt_members] if preset.adapt_members else splits["test"]
                    adapted = np.array([member_returns(population, [m], learner.adapt(policy, population, m),
                                                       preset.eval_episodes, seed=seed)[0] for m in members])
                    zero, expert = (b[: len(members)] for b in baselines["test"])
                    results.setdefault(("palm+adapt", "test"), []).append(normalized_rewards(adapted, zero, expert)[0])
                timing[f"{spec_name} {name} seed {seed}"] = time.perf_counter() - t1
        for split in ("train", "test"):
            results[("oracle", split)] = [normalized_rewards(baselines[split][1], *baselines[split])[0]]
        for (name, split), values in results.items():
            rows.append({"spec": spec_name, "learner": name, "split": "IND" if split == "train" else "OOD",
                         "mean": float(np.mean(values)), "std": float(np.std(values)), "seeds": len(values)})
    write_results(out, rows, timing, preset_name)
    with open(os.path.join(out, "adaptation.json"), "w", encoding="utf-8") as handle:
        json.dump(selections, handle, indent=2)
    return {"rows": rows, "timing": timing, "adaptation": selections}


def write_results(out: str, rows: list[dict[str, Any]], timing: dict[str, float], preset_name: str) -> None:
    with open(os.path.join(out, "results.csv"), "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=["spec", "learner", "split", "mean", "std", "seeds"])
        writer.writeheader()
        writer.writerows(rows)
    order = ["palm", "palm+adapt", "rnn", "mlp", "oracle"]
    lines = [f"# Results: preset {preset_name}", "", "Normalized reward, mean +- std over seeds.", "",
             "| spec | learner | IND | OOD |", "|---|---|---|---|"]
    for spec in sorted({r["spec"] for r in rows}):
        for name in order:
            cells = {r["split"]: f"{r['mean']:.2f} +- {r['std']:.2f} ({r['seeds']})" for r in rows if r["spec"] == spec and r["learner"] == name}
            if cells:
                lines.append(f"| {spec} | {name} | {cells.get('IND', '-')} | {cells.get('OOD', '-')} |")
    lines += ["", f"Total wall time: {sum(timing.values()) / 60:.1f} min", ""]
    with open(os.path.join(out, "results.md"), "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines))
    with open(os.path.join(out, "timing.json"), "w", encoding="utf-8") as handle:
        json.dump(timing, handle, indent=2)
    write_bar_chart(os.path.join(out, "results.png"), rows, order)


def write_bar_chart(path: str, rows: list[dict[str, Any]], order: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    specs = sorted({r["spec"] for r in rows})
    fig, axes = plt.subplots(1, len(specs), figsize=(5 * len(specs), 3.2), squeeze=False)
    for ax, spec in zip(axes[0], specs):
        for offset, split in ((-0.2, "IND"), (0.2, "OOD")):
            picked = [next((r for r in rows if r["spec"] == spec and r["learner"] == n and r["split"] == split), None) for n in order]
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
