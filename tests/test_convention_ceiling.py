"""tools/convention_ceiling.py: the best known convention per new person, read from per-member returns."""

import numpy as np
import pytest

from project_tools import load_tool


def _people():
    # 2 people; draw j's zero robot 0, own experts 10; draws 0 and 2's experts, choosing and scoring episodes
    return {"zero": [0.0, 0.0], "own": [10.0, 10.0],
            "choose": {"0": [5.0, 1.0], "2": [2.0, 8.0]}, "score": {"0": [4.0, 2.0], "2": [3.0, 6.0]}}


def test_readings_by_hand():
    figures = load_tool("convention_ceiling").ceiling(_people(), robot_draw=0)
    assert figures["own"] == pytest.approx(0.3)  # draw 0 scores 4 and 2
    assert figures["mean"] == pytest.approx(0.375)  # 0.3 and 0.45
    assert figures["best draw"] == pytest.approx(0.45)  # draw 2 chose best (mean 5 against 3), scores 3 and 6
    assert figures["best per person"] == pytest.approx(0.5)  # person 0 takes draw 0 (5 > 2): 4; person 1 draw 2: 6


def test_a_choice_is_scored_on_other_episodes():
    people = _people()
    people["score"]["0"] = [0.0, 2.0]  # draw 0 chose best for person 0 but scores nothing with them on the scoring episodes
    assert load_tool("convention_ceiling").ceiling(people, robot_draw=2)["best per person"] == pytest.approx(0.3)  # 0 and 6


def test_summary_reads_the_next_draws_people():
    tool = load_tool("convention_ceiling")
    # robot draw 1 meets draw 0's people, whom draw 1's experts help as well as their own
    as_own = {"zero": [0.0, 0.0], "own": [10.0, 10.0], "choose": {"1": [1.0, 1.0]}, "score": {"1": [10.0, 10.0]}}
    out = tool.summary({"1": _people(), "0": as_own}, draws=2)  # robot draw 0 meets draw 1's people: _people()
    assert out["own"]["mean"] == pytest.approx((0.3 + 1.0) / 2)
    assert out["best per person"]["mean"] == pytest.approx((0.5 + 1.0) / 2)
    assert out["own"]["low"] < out["own"]["mean"] < out["own"]["high"]
    assert np.isfinite(out["mean"]["high"])


def test_robots_keep_is_the_best_per_person_over_the_robots_own_people_score():
    tool = load_tool("convention_ceiling")
    theirs = {**_people(), "self": [5.0, 5.0]}  # draw 1's people; draw 1's robot scores 0.5 with them
    mine = {"zero": [0.0, 0.0], "own": [10.0, 10.0], "self": [8.0, 8.0],  # draw 0's robot scores 0.8 with its own
            "choose": {"1": [1.0, 1.0]}, "score": {"1": [4.0, 4.0]}}
    out = tool.summary({"1": {**theirs, "score": {"0": [4.0, 2.0], "2": [3.0, 6.0]}}, "0": mine}, draws=2)
    assert out["own people"]["mean"] == pytest.approx((0.8 + 0.5) / 2)
    assert out["keeps"]["mean"] == pytest.approx((0.5 / 0.8 + 0.4 / 0.5) / 2)  # pair 0: 0.5 of 0.8; pair 1: draw 1's 0.4 of 0.5
