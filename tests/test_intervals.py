"""The results' intervals on made-up evaluations, with the answers worked out by hand."""

import numpy as np
import pytest

from experiments.intervals import bootstrap, paired_difference, probability_of_improvement


def mean_of(run):
    return run["x"].mean(-1)


def test_two_runs_constant_within_each():
    """Members equal within a run, so only the run draw matters: the mean of 2 runs drawn from scores
    {0, 1} is 0, 0.5 or 1 with probabilities 1/4, 1/2, 1/4, so the 95 % interval is [0, 1]."""
    runs = [{"x": np.zeros(5)}, {"x": np.ones(5)}]
    estimate, low, high = bootstrap(runs, mean_of, reps=4000)
    assert (estimate, low, high) == (0.5, 0.0, 1.0)


def test_one_run_matches_the_normal_interval_of_a_mean():
    """One run of 400 members from N(2, 1): the percentile interval of the mean is about 2 +- 1.96 / 20."""
    x = np.random.default_rng(1).normal(2.0, 1.0, size=400)
    estimate, low, high = bootstrap([{"x": x}], mean_of, reps=4000)
    half = 1.96 * x.std(ddof=1) / np.sqrt(len(x))
    assert estimate == pytest.approx(x.mean())
    assert low == pytest.approx(x.mean() - half, abs=0.01) and high == pytest.approx(x.mean() + half, abs=0.01)


def test_paired_rows_keep_their_pairs():
    """After = before + 0.1 on every member: every resample's difference is exactly 0.1, however the
    members spread; an unpaired comparison of the same numbers would be wide."""
    before = np.random.default_rng(2).normal(0.0, 1.0, size=30)
    runs = [{"before": before, "after": before + 0.1}, {"before": before[::-1].copy(), "after": before[::-1] + 0.1}]
    estimate, low, high = paired_difference(runs, lambda r: r["after"].mean(-1), lambda r: r["before"].mean(-1))
    assert estimate == pytest.approx(0.1) and low == pytest.approx(0.1) and high == pytest.approx(0.1)


def test_probability_of_improvement_by_hand():
    """X's runs score 1 and 2, Y's 0 and 3: of the 4 pairs X wins (1, 0) and (2, 0), so 1/2; a tie counts half."""
    x = [{"x": np.array([1.0])}, {"x": np.array([2.0])}]
    y = [{"x": np.array([0.0])}, {"x": np.array([3.0])}]
    assert probability_of_improvement(x, y, mean_of)[0] == 0.5
    assert probability_of_improvement(x, [{"x": np.array([1.0])}], mean_of)[0] == 0.75  # (1 = 1: 1/2) and (2 > 1: 1)
    better = probability_of_improvement(x, [{"x": np.array([-1.0])}], mean_of)
    assert better == (1.0, 1.0, 1.0)


def test_normalized_mean_return_by_hand():
    """Members' returns learned 3, 5; zero 1, 1; expert 5, 9: (4 - 1) / (7 - 1) = 0.5."""
    from experiments.intervals import normalized_mean_return_score

    run = {"learned": np.array([3.0, 5.0]), "zero": np.array([1.0, 1.0]), "expert": np.array([5.0, 9.0])}
    assert normalized_mean_return_score(run) == 0.5
    assert bootstrap([run, run], normalized_mean_return_score)[0] == 0.5


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="bootstrap: expected at least one run"):
        bootstrap([], mean_of)
    with pytest.raises(ValueError, match="one common, nonzero length"):
        bootstrap([{"x": np.zeros(3), "y": np.zeros(2)}], mean_of)
