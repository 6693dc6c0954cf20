"""Confidence intervals, tests and probabilities of improvement over independent replicates.

A *replicate* is one run of the whole pipeline that a learner's score depends on: a population draw,
a training seed and an evaluation draw. A learner's score on a split is the mean over its replicates
of each replicate's score (its normalized mean return over the split's members), so the member noise
is inside each replicate's score and the replicates are the independent units. The intervals are
Student's t over replicate scores (``scipy.stats``):

- a mean: the one-sample t interval (:func:`mean_interval`);
- a difference of two learners: Welch's t interval and its two-sided p-value (:func:`difference`);
- a paired difference, two rows measured on the same replicates (one policy before and after
  adaptation, or two learners trained on the same population draws): the paired t interval and p;
- the probability of improvement P(a replicate of X scores above one of Y, ties half), with a
  percentile bootstrap interval over replicates, flagged ``degenerate`` where every resample gives
  the same value (with 3 replicates apart, every resample agrees: the interval says nothing).

Their coverage is measured, not assumed: ``tests/test_interval_coverage.py`` simulates hierarchical
data (replicates of member scores, normal and skewed, 3, 5 and 10 replicates) and pins it within
0.93-0.97 at 95 % (docs/protocol.md, "Intervals"). The percentile bootstrap these tables used
before covered 0.75 with 3 replicates. :func:`replicates_needed` is the power plan's arithmetic.
A row of one replicate (the references) has no interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from learners.evaluation import normalized_mean_return

__all__ = ["CONFIDENCE", "METHOD", "Comparison", "Estimate", "Superiority", "difference", "difference_bounds",
           "mean_bounds", "mean_interval", "normalized_mean_return_score", "probability_of_improvement",
           "replicates_needed", "superiority"]

CONFIDENCE = 0.95  #: the intervals' nominal coverage
POI_REPS = 2000  #: bootstrap resamples of a probability of improvement's interval
#: the one line every table carries about its intervals
METHOD = ("Intervals: 95 % Student t over replicates (each replicate one run: population draw, training seed, "
          "evaluation); a difference: Welch's t, or paired t where both rows come from the same replicates; p: that "
          "test's two-sided p-value; P(X > Y): percentile bootstrap over replicates. A row of one run has none.")


@dataclass(frozen=True)
class Estimate:
    """A mean over ``n`` replicates and its interval (``nan`` bounds with one replicate)."""
    estimate: float
    low: float
    high: float
    n: int


@dataclass(frozen=True)
class Comparison:
    """X - Y: the estimate, its interval, the two-sided p-value of no difference and the test used."""
    estimate: float
    low: float
    high: float
    p: float
    method: str  #: "welch" or "paired"


@dataclass(frozen=True)
class Superiority:
    """P(a replicate of X > one of Y) with its interval; ``degenerate``: every resample agreed."""
    estimate: float
    low: float
    high: float
    degenerate: bool


def normalized_mean_return_score(run: dict[str, np.ndarray], learned: str = "learned") -> float:
    """:func:`learners.evaluation.normalized_mean_return` of a replicate's ``learned`` returns
    against its ``zero`` and ``expert`` returns on the same members."""
    return float(normalized_mean_return(np.asarray(run[learned], float), np.asarray(run["zero"], float),
                                        np.asarray(run["expert"], float)))


def _scores(values, what: str, least: int = 1) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if array.ndim == 0 or array.shape[-1] < least:
        raise ValueError(f"{what}: expected at least {least} replicate score(s) along the last axis, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{what}: expected finite replicate scores, got {array.ravel()[~np.isfinite(array.ravel())][:3]}")
    return array


def _bounds(estimate: np.ndarray, se: np.ndarray, df: np.ndarray, confidence: float) -> tuple[np.ndarray, np.ndarray]:
    half = stats.t.ppf(0.5 + confidence / 2, df) * se
    half = np.where(se == 0, 0.0, half)  # no spread: the interval is the point (df may be nan there)
    return estimate - half, estimate + half


def mean_bounds(scores, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """The t interval of the mean of ``scores`` along the last axis (vectorized over leading axes)."""
    x = _scores(scores, "mean_bounds", 2)
    n = x.shape[-1]
    return _bounds(x.mean(-1), x.std(-1, ddof=1) / math.sqrt(n), np.full(x.shape[:-1], n - 1.0), confidence)


def difference_bounds(x, y, *, paired: bool = False, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """The interval of mean(x) - mean(y) along the last axis: Welch's, or the paired t interval."""
    if paired:
        x, y = _scores(x, "difference_bounds (x)", 2), _scores(y, "difference_bounds (y)", 2)
        if x.shape != y.shape:
            raise ValueError(f"difference_bounds: paired rows need the same replicates, got shapes {x.shape} and {y.shape}")
        return mean_bounds(x - y, confidence)
    x, y = _scores(x, "difference_bounds (x)", 2), _scores(y, "difference_bounds (y)", 2)
    vx, vy = x.var(-1, ddof=1) / x.shape[-1], y.var(-1, ddof=1) / y.shape[-1]
    with np.errstate(invalid="ignore", divide="ignore"):  # Welch-Satterthwaite degrees of freedom
        df = (vx + vy) ** 2 / (vx ** 2 / (x.shape[-1] - 1) + vy ** 2 / (y.shape[-1] - 1))
    return _bounds(x.mean(-1) - y.mean(-1), np.sqrt(vx + vy), df, confidence)


def mean_interval(scores, confidence: float = CONFIDENCE) -> Estimate:
    """The mean of 1-D replicate ``scores`` and its t interval (``nan`` bounds for one replicate)."""
    x = _scores(scores, "mean_interval")
    if x.ndim != 1:
        raise ValueError(f"mean_interval: expected a 1-D array of replicate scores, got shape {x.shape}")
    if len(x) < 2:
        return Estimate(float(x.mean()), math.nan, math.nan, len(x))
    low, high = mean_bounds(x, confidence)
    return Estimate(float(x.mean()), float(low), float(high), len(x))


def difference(x, y, *, paired: bool = False, confidence: float = CONFIDENCE) -> Comparison:
    """mean(x) - mean(y) over 1-D replicate scores with its interval and p-value: Welch's t, or the
    paired t (``paired``: x[i] and y[i] come from replicate i). ``nan`` bounds and p where a row has
    one replicate; p is 1 where neither row varies and the means agree, 0 where they differ."""
    x, y = _scores(x, "difference (x)"), _scores(y, "difference (y)")
    if x.ndim != 1 or y.ndim != 1:
        raise ValueError(f"difference: expected 1-D arrays of replicate scores, got shapes {x.shape} and {y.shape}")
    gap = float(x.mean() - y.mean())
    method = "paired" if paired else "welch"
    if paired and len(x) != len(y):
        raise ValueError(f"difference: paired rows need the same replicates, got {len(x)} and {len(y)}")
    if min(len(x), len(y)) < 2:
        return Comparison(gap, math.nan, math.nan, math.nan, method)
    low, high = difference_bounds(x, y, paired=paired, confidence=confidence)
    spread = np.std(x - y) if paired else max(np.std(x), np.std(y))
    if spread == 0:  # scipy's t statistic is undefined there
        p = 1.0 if gap == 0 else 0.0
    else:
        test = stats.ttest_rel(x, y) if paired else stats.ttest_ind(x, y, equal_var=False)
        p = float(test.pvalue)
    return Comparison(gap, float(low), float(high), p, method)


def superiority(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over every pair of an element of ``x`` and one of ``y`` (last axes)."""
    x, y = np.asarray(x, float)[..., :, None], np.asarray(y, float)[..., None, :]
    return ((x > y) + 0.5 * (x == y)).mean((-2, -1))


def probability_of_improvement(x, y, *, confidence: float = CONFIDENCE, reps: int = POI_REPS, seed: int = 0) -> Superiority:
    """P(a replicate of X scores above one of Y) from 1-D replicate scores, with the percentile interval
    of ``scipy.stats.bootstrap`` (each row resampled on its own). ``degenerate``: the resamples all gave
    one value (as when every replicate of X beats every one of Y), so the interval is no evidence."""
    x, y = _scores(x, "probability_of_improvement (x)"), _scores(y, "probability_of_improvement (y)")
    estimate = float(superiority(x, y))
    if min(len(x), len(y)) < 2:
        return Superiority(estimate, math.nan, math.nan, True)
    result = stats.bootstrap((x, y), lambda a, b, axis=-1: superiority(a, b), vectorized=True, paired=False,
                             n_resamples=reps, confidence_level=confidence, method="percentile",
                             random_state=np.random.default_rng(seed))
    low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    degenerate = bool(np.ptp(result.bootstrap_distribution) == 0)
    return Superiority(estimate, low, high, degenerate)


def replicates_needed(spread: float, detect: float = 0.10, *, power: float = 0.80, confidence: float = CONFIDENCE,
                      paired: bool = False, most: int = 1000) -> int:
    """The fewest replicates per learner for a two-sided t test at ``1 - confidence`` to detect a true
    difference ``detect`` with probability ``power``, where a replicate's score has standard deviation
    ``spread`` (``paired``: the spread of the paired differences). Exact, by the noncentral t."""
    for name, value in (("spread", spread), ("detect", detect)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"replicates_needed: {name} must be a positive finite number, got {value!r}")
    if not 0 < power < 1:
        raise ValueError(f"replicates_needed: power must be in (0, 1), got {power!r}")
    for n in range(2, most + 1):
        df = n - 1 if paired else 2 * n - 2
        shift = detect / (spread * math.sqrt((1 if paired else 2) / n))
        critical = stats.t.ppf(0.5 + confidence / 2, df)
        if stats.nct.sf(critical, df, shift) + stats.nct.cdf(-critical, df, shift) >= power:
            return n
    raise ValueError(f"replicates_needed: more than {most} replicates for {detect} at spread {spread}")
