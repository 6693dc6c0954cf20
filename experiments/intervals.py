"""Confidence intervals and probabilities of improvement, as the field reports them (Agarwal et al.,
"Deep RL at the edge of the statistical precipice", NeurIPS 2021), on the pipeline's evaluations.

A score here is computed per *run* (one training seed of a learner on one population build; a
reference robot has one run) from its *members* (the split's humans, each a row of paired arrays:
the learner's return, the zero robot's and the expert's on that member). The point estimate is the
mean over runs of the run's score. Its 95 % interval is a two-level percentile bootstrap: draw the
runs with replacement, and within each drawn run its members with replacement (every array of a
run resampled with the same indices, so pairs stay paired), ``reps`` times. With 3 seeds the run
level is coarse, which is the point: the interval is as wide as 3 seeds allow.

The probability of improvement of X over Y is P(score of a run of X > score of a run of Y), ties
counted half, over every pair of their runs; its interval comes from the same bootstrap (both
resampled independently). For paired rows (one policy before and after adaptation on the same
humans) use :func:`paired_difference`: the same resampled runs and members for both.

The arithmetic is numpy; the seed of the resampling is fixed, so a table is reproducible.
"""

from __future__ import annotations

from typing import Callable, Mapping, Sequence

import numpy as np

from learners.evaluation import normalized_mean_return

__all__ = ["CONFIDENCE", "REPS", "Run", "bootstrap", "interval", "normalized_mean_return_score", "paired_difference",
           "probability_of_improvement", "resampled_scores", "superiority"]

CONFIDENCE = 0.95  #: the intervals' coverage
REPS = 2000  #: bootstrap resamples per interval
Run = Mapping[str, np.ndarray]  #: one run's members: named arrays of equal length (e.g. learned, zero, expert returns)
#: a run's score from its members along the last axis, vectorized over any leading (resample) axes
Score = Callable[[Run], np.ndarray]


def normalized_mean_return_score(run: Run, learned: str = "learned") -> np.ndarray:
    """:func:`learners.evaluation.normalized_mean_return` of a run's ``learned`` returns (last axis: members)."""
    return normalized_mean_return(run[learned], run["zero"], run["expert"])


def _check(runs: Sequence[Run], what: str) -> list[dict[str, np.ndarray]]:
    if len(runs) == 0:
        raise ValueError(f"{what}: expected at least one run, got none")
    out = []
    for run in runs:
        arrays = {k: np.asarray(v, dtype=float) for k, v in run.items()}
        lengths = {a.shape[-1] if a.ndim else 0 for a in arrays.values()}
        if len(lengths) != 1 or 0 in lengths:
            raise ValueError(f"{what}: expected each run's arrays to have one common, nonzero length, got {sorted(lengths)}")
        out.append(arrays)
    return out


def _draw(runs: list[dict[str, np.ndarray]], score: Score, reps: int, rng: np.random.Generator) -> np.ndarray:
    """[reps, runs]: per resample, the scores of the runs drawn with replacement, each drawn run with its
    own draw of members with replacement (one index set for all of a run's arrays)."""
    count = len(runs)
    chosen = rng.integers(count, size=(reps, count))
    out = np.zeros((reps, count))
    for k, run in enumerate(runs):
        n = next(iter(run.values())).shape[-1]
        rows = rng.integers(n, size=(reps, count, n))
        out = np.where(chosen == k, score({name: values[rows] for name, values in run.items()}), out)
    return out


def resampled_scores(runs: Sequence[Run], score: Score, *, reps: int = REPS, seed: int = 0) -> np.ndarray:
    """[reps, runs] run scores of the two-level bootstrap: the draws an interval (their row means) and a
    probability of improvement (:func:`superiority` of two such arrays) are read from, computed once."""
    return _draw(_check(runs, "resampled_scores"), score, reps, np.random.default_rng(seed))


def interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The percentile interval of bootstrap ``values`` (the non-finite ones left out)."""
    tail = (1.0 - confidence) / 2
    finite = values[np.isfinite(values)]
    if len(finite) == 0:
        return float("nan"), float("nan")
    return float(np.quantile(finite, tail)), float(np.quantile(finite, 1.0 - tail))


def bootstrap(runs: Sequence[Run], score: Score, *, reps: int = REPS, confidence: float = CONFIDENCE,
              seed: int = 0) -> tuple[float, float, float]:
    """(estimate, low, high): the mean over runs of ``score(run)``, and its two-level bootstrap interval."""
    checked = _check(runs, "bootstrap")
    estimate = float(np.mean([score(run) for run in checked]))
    values = _draw(checked, score, reps, np.random.default_rng(seed)).mean(1)
    return (estimate, *interval(values, confidence))


def paired_difference(runs: Sequence[Run], score_a: Score, score_b: Score, *, reps: int = REPS,
                      confidence: float = CONFIDENCE, seed: int = 0) -> tuple[float, float, float]:
    """(estimate, low, high) of mean over runs of score_a(run) - score_b(run), both read from the same
    runs and members (e.g. after and before adaptation on the same humans)."""
    return bootstrap(runs, lambda run: score_a(run) - score_b(run), reps=reps, confidence=confidence, seed=seed)


def superiority(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over every pair of a row of ``x`` and a row of ``y`` (last axes: runs)."""
    x, y = x[..., :, None], y[..., None, :]
    return ((x > y) + 0.5 * (x == y)).mean((-2, -1))


def probability_of_improvement(runs_x: Sequence[Run], runs_y: Sequence[Run], score: Score, *, reps: int = REPS,
                               confidence: float = CONFIDENCE, seed: int = 0) -> tuple[float, float, float]:
    """(estimate, low, high) of the probability that a run of X scores above a run of Y."""
    x, y = _check(runs_x, "probability_of_improvement (X)"), _check(runs_y, "probability_of_improvement (Y)")
    estimate = float(superiority(np.array([score(r) for r in x], dtype=float), np.array([score(r) for r in y], dtype=float)))
    rng = np.random.default_rng(seed)
    values = superiority(_draw(x, score, reps, rng), _draw(y, score, reps, rng))
    return (estimate, *interval(values, confidence))
