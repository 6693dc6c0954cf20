"""Figures of the pipeline: the results bar chart (in the style of the paper's figure) and each
training run's learning curve."""

from __future__ import annotations

import math
import os
from typing import Any, Sequence

from assistive_marl.files import atomic_path
from experiments.tables import ordered_robots
from learners.rl.logger import read_log

__all__ = ["save_figure", "write_bar_chart", "write_learning_curve"]


def save_figure(fig: Any, path: str) -> None:
    """A PNG written whole or not at all (a reader, or ``export``, never sees half of one)."""
    with atomic_path(path) as partial:
        fig.savefig(partial, dpi=100, format="png")


def write_bar_chart(path: str, rows: list[dict[str, Any]], learners: Sequence[str] = ()) -> None:
    """``results.png``: per population, each robot's normalized mean return in and out of distribution
    (the measure the conclusions read), with its 95 % bootstrap interval as the error bar."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    specs = sorted({r["spec"] for r in rows})
    if not specs:  # nothing finished yet (a snapshot of a run just started): no figure
        return
    fig, axes = plt.subplots(1, len(specs), figsize=(6 * len(specs), 3.4), squeeze=False)
    for ax, spec in zip(axes[0], specs):
        order = ordered_robots({r["robot"] for r in rows if r["spec"] == spec}, learners)
        for offset, split in ((-0.2, "IND"), (0.2, "OOD")):
            picked = [next((r for r in rows if r["spec"] == spec and r["robot"] == n and r["split"] == split), None) for n in order]
            xs = [i + offset for i, r in enumerate(picked) if r]
            shown = [r for r in picked if r]
            means = [r["pooled_mean"] for r in shown]
            # a row of one run has no interval (nan bounds): no bar
            below = [_half(r["pooled_mean"] - r.get("pooled_low", r["pooled_mean"])) for r in shown]
            above = [_half(r.get("pooled_high", r["pooled_mean"]) - r["pooled_mean"]) for r in shown]
            ax.bar(xs, means, 0.4, yerr=[below, above], label=split, capsize=3)
        ax.set_xticks(range(len(order)), order, rotation=20)
        ax.set_title(spec)
        ax.set_ylabel("normalized mean return (95 % CI)")
        ax.axhline(0, color="black", linewidth=0.5)
        ax.legend()
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def write_learning_curve(run_dir: str) -> None:
    """``learning_curve.png`` beside a training run's ``log.csv``: the episode return per iteration."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_log(os.path.join(run_dir, "log.csv"))
    its = [int(r["iteration"]) for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(its, [float(r["return"]) for r in rows], label="episode return")
    ax.set_xlabel("iteration")
    ax.set_ylabel("return")
    if rows and "pred" in rows[0]:  # learners with a prediction loss (PALM) log its unweighted value
        twin = ax.twinx()
        twin.plot(its, [float(r["pred"]) for r in rows], color="tab:orange", label="L_pred")
        twin.set_ylabel("L_pred")
    ax.set_title(os.path.basename(run_dir))
    fig.tight_layout()
    save_figure(fig, os.path.join(run_dir, "learning_curve.png"))
    plt.close(fig)


def _half(width: float) -> float:
    """An error bar's half-width: 0 where the row has no interval."""
    return max(width, 0.0) if math.isfinite(width) else 0.0
