"""The results' intervals and tests on made-up replicate scores, with the answers worked out by hand
(t quantiles from tables: t(0.975, 2) = 4.3027, t(0.975, 1) = 12.7062)."""

import math

import numpy as np
import pytest

from experiments.intervals import (difference, mean_interval, normalized_mean_return_score, probability_of_improvement,
                                   replicates_needed, superiority)


def test_mean_interval_of_three_replicates_by_hand():
    """Scores 1, 2, 3: mean 2, sample sd 1, se 1 / sqrt(3); half-width 4.3027 / sqrt(3) = 2.4841."""
    estimate = mean_interval([1.0, 2.0, 3.0])
    assert (estimate.estimate, estimate.n) == (2.0, 3)
    assert estimate.low == pytest.approx(2 - 2.48414, abs=1e-4) and estimate.high == pytest.approx(2 + 2.48414, abs=1e-4)
    one = mean_interval([0.7])
    assert one.estimate == 0.7 and math.isnan(one.low) and math.isnan(one.high)  # one run: no interval
    assert mean_interval([0.5, 0.5, 0.5]) == type(one)(0.5, 0.5, 0.5, 3)  # no spread: the point


def test_welch_difference_by_hand():
    """x = 1, 2, 3 and y = 0, 0, 3: means 2 and 1; variances 1 and 3, so se = sqrt(1/3 + 1) = 1.1547 and
    Welch's df = (4/3)^2 / ((1/9) / 2 + 1 / 2) = 3.2; t = 1 / 1.1547 = 0.866."""
    from scipy import stats

    test = difference([1.0, 2.0, 3.0], [0.0, 0.0, 3.0])
    se, df = math.sqrt(1 / 3 + 1), (4 / 3) ** 2 / ((1 / 9) / 2 + 1 / 2)
    assert df == pytest.approx(3.2)
    half = stats.t.ppf(0.975, df) * se
    assert (test.estimate, test.method) == (1.0, "welch")
    assert test.low == pytest.approx(1 - half) and test.high == pytest.approx(1 + half)
    assert test.p == pytest.approx(2 * stats.t.sf(1 / se, df))


def test_paired_difference_by_hand():
    """Before 1, 5, 9 and after 1.2, 5.19, 9.21: differences 0.2, 0.19, 0.21, mean 0.2, sd 0.01: the
    paired interval 0.2 +- 4.3027 * 0.01 / sqrt(3) = [0.1752, 0.2248] excludes 0, where Welch's on the
    same numbers (the replicates' own spread, 4) is wide."""
    after, before = [1.2, 5.19, 9.21], [1.0, 5.0, 9.0]
    paired = difference(after, before, paired=True)
    assert paired.estimate == pytest.approx(0.2) and paired.method == "paired"
    assert paired.low == pytest.approx(0.17516, abs=1e-4) and paired.high == pytest.approx(0.22484, abs=1e-4)
    assert paired.p < 0.05 < difference(after, before).p
    with pytest.raises(ValueError, match="paired rows need the same replicates, got 3 and 2"):
        difference(after, [1.0, 2.0], paired=True)


def test_two_replicates_give_the_wide_interval_they_should():
    """Gains 0.2 and 0.1: mean 0.15, sd 0.0707, se 0.05; with 1 degree of freedom 0.15 +- 12.7062 * 0.05."""
    gain = difference([0.6, 0.5], [0.4, 0.4], paired=True)
    assert gain.low == pytest.approx(0.15 - 0.63531, abs=1e-4) and gain.high == pytest.approx(0.15 + 0.63531, abs=1e-4)


def test_probability_of_improvement_by_hand_and_its_degenerate_interval():
    """X's runs score 1 and 2, Y's 0 and 3: of the 4 pairs X wins (1, 0) and (2, 0), so 1/2; a tie counts
    half. Every run of X above every run of Y: 1, and every resample agrees, so it is flagged."""
    assert superiority(np.array([1.0, 2.0]), np.array([0.0, 3.0])) == 0.5
    assert superiority(np.array([1.0, 2.0]), np.array([1.0])) == 0.75
    mixed = probability_of_improvement([1.0, 2.0, 3.0], [0.0, 2.5, -1.0])
    assert mixed.estimate == pytest.approx(7 / 9) and not mixed.degenerate and mixed.low < mixed.estimate <= mixed.high
    apart = probability_of_improvement([1.0, 2.0, 3.0], [0.0, 0.5, -1.0])
    assert (apart.estimate, apart.low, apart.high, apart.degenerate) == (1.0, 1.0, 1.0, True)


def test_replicates_needed_against_the_normal_approximation():
    """n = 2 (z_0.975 + z_0.8)^2 s^2 / d^2 = 15.70 s^2 / d^2 by the normal approximation; the t test needs
    a replicate or so more: spread 0.1, difference 0.1 -> 15.7 by the normal, 17 exactly."""
    assert replicates_needed(0.1, 0.1) == 17
    assert replicates_needed(0.061) == 7 and replicates_needed(0.204) == 67  # the records' seed spreads
    assert replicates_needed(0.1, 0.1, paired=True) == 10  # n = 7.85 + the t's share, on the differences' spread
    with pytest.raises(ValueError, match="spread must be a positive finite number, got nan"):
        replicates_needed(float("nan"))


def test_normalized_mean_return_by_hand():
    """Members' returns learned 3, 5; zero 1, 1; expert 5, 9: (4 - 1) / (7 - 1) = 0.5."""
    run = {"learned": np.array([3.0, 5.0]), "zero": np.array([1.0, 1.0]), "expert": np.array([5.0, 9.0])}
    assert normalized_mean_return_score(run) == 0.5


def test_bad_input_is_named():
    with pytest.raises(ValueError, match=r"mean_interval: expected at least 1 replicate score\(s\)"):
        mean_interval([])
    with pytest.raises(ValueError, match="difference \\(x\\): expected finite replicate scores"):
        difference([1.0, float("nan")], [1.0, 2.0])
