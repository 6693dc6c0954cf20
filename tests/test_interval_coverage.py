"""The intervals' coverage, measured on simulated hierarchical data and pinned to the figures in
docs/protocol.md ("Intervals"), which this module's ``coverage_table`` wrote.

A trial draws ``n`` replicates; replicate i's score is the mean over 32 members of (its replicate
effect + member noise), the replicate effects normal or skewed (centred gamma of shape 2, skewness
1.41: a few seeds far above the rest), sd 0.06 (the records' seed spread on reacher-far) and the
member noise sd 0.2. A mean: is 0 inside the t interval? A difference: two learners of replicate sd
0.06 and 0.12 (Welch). A paired difference: both learners share each replicate's population effect
(sd 0.10) plus their own (sd 0.05), and the paired t interval is read. 4,000 trials each (Monte
Carlo standard error 0.0034 at 0.95).
"""

import re
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from experiments.intervals import difference_bounds, mean_bounds

TRIALS, MEMBERS = 4000, 32
DOC = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"


def _effects(rng, shape, skewed: bool) -> np.ndarray:
    if not skewed:
        return rng.normal(size=shape)
    g = rng.gamma(2.0, size=shape)
    return (g - 2.0) / np.sqrt(2.0)


def _replicates(rng, n: int, sd: float, skewed: bool, shared: np.ndarray | None = None) -> np.ndarray:
    """[TRIALS, n] replicate scores of true mean 0: replicate effect (+ a shared one) + mean member noise."""
    effect = sd * _effects(rng, (TRIALS, n), skewed) + (0.0 if shared is None else shared)
    members = 0.2 * _effects(rng, (TRIALS, n, MEMBERS), skewed)
    return effect + members.mean(-1)


def _covered(low, high) -> float:
    return float(np.mean((low <= 0.0) & (0.0 <= high)))


def coverage_table(seed: int = 0) -> dict[tuple[str, int], dict[str, float]]:
    """{(shape, n): {"mean", "difference", "paired", "percentile bootstrap"}}: the share of trials whose
    95 % interval holds the true value 0."""
    out = {}
    for skewed in (False, True):
        for n in (3, 5, 10):
            rng = np.random.default_rng([seed, skewed, n])
            x = _replicates(rng, n, 0.06, skewed)
            y = _replicates(rng, n, 0.12, skewed)
            population = 0.10 * _effects(rng, (TRIALS, n), skewed)
            a, b = _replicates(rng, n, 0.05, skewed, population), _replicates(rng, n, 0.05, skewed, population)
            boot = stats.bootstrap((x,), np.mean, axis=-1, vectorized=True, n_resamples=1000, method="percentile",
                                   random_state=rng).confidence_interval
            out[("skewed" if skewed else "normal", n)] = {
                "mean": _covered(*mean_bounds(x)),
                "difference": _covered(*difference_bounds(x, y)),
                "paired": _covered(*difference_bounds(a, b, paired=True)),
                "percentile bootstrap": _covered(boot.low, boot.high)}
    return out


def _documented() -> dict[tuple[str, int], dict[str, float]]:
    """The coverage table of docs/protocol.md, read back."""
    rows = re.findall(r"^\| (normal|skewed) \| (\d+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|$", DOC.read_text(), re.M)
    return {(shape, int(n)): dict(zip(("mean", "difference", "paired", "percentile bootstrap"), map(float, v)))
            for shape, n, *v in rows}


@pytest.fixture(scope="module")
def measured():
    return coverage_table()


def test_t_intervals_hold_their_coverage_from_3_to_10_replicates(measured):
    for key, figures in measured.items():
        for what in ("mean", "difference", "paired"):
            assert 0.93 <= figures[what] <= 0.97, (key, what, figures[what])


def test_the_percentile_bootstrap_of_3_replicates_undercovers(measured):
    """Why the tables left it: resampling 3 replicates never reaches past them."""
    assert measured[("normal", 3)]["percentile bootstrap"] < 0.80


def test_the_docs_show_the_measured_figures(measured):
    documented = _documented()
    assert set(documented) == set(measured), "docs/protocol.md's coverage table has other rows"
    for key, figures in measured.items():
        for what, value in figures.items():
            assert documented[key][what] == pytest.approx(value, abs=0.0005), (key, what)
