"""BedBathing-v0's physics: wiping the patch cleans it, hovering or wiping elsewhere does not."""

import numpy as np
import pytest

import assistive_marl
from assistive_marl.scripted import bathing_robot


def run(along, robot, seed=0):
    env = assistive_marl.make("BedBathing-v0")
    env.reset(seed=seed, options={"condition": {"patch": {"along": along}}})
    newly, fractions = [], []
    while env.agents:
        _, rewards, _, _, infos = env.step({"human_0": np.zeros(4), "robot_0": robot(env)})
        newly.append(infos["robot_0"]["newly_cleaned"])
        fractions.append(infos["robot_0"]["cleaned_fraction"])
        assert infos["robot_0"]["reward_clean"] == pytest.approx(newly[-1])
    cleaned = env._cleaned.copy()
    env.close()
    return np.array(newly), np.array(fractions), cleaned


@pytest.mark.parametrize("along", [0.3, 0.5, 0.7])
def test_wiping_the_patch_cleans_it(along):
    newly, fractions, cleaned = run(along, bathing_robot)
    assert fractions[-1] >= 0.5  # most of the 36 points
    assert np.all(np.diff(fractions) >= 0)  # the cleaned fraction only rises
    # never cleaned twice: the points counted as new add up to the points cleaned
    assert newly.sum() == cleaned.sum() == round(fractions[-1] * 36)


def test_hovering_cleans_nothing():
    newly, fractions, _ = run(0.5, lambda env: bathing_robot(env, approach_steps=1000))
    assert newly.sum() == 0 and fractions[-1] == 0.0


@pytest.mark.parametrize("along, offset", [(0.3, 0.15), (0.7, -0.15)])
def test_wiping_outside_the_patch_counts_nothing(along, offset):
    env = assistive_marl.make("BedBathing-v0")
    env.reset(seed=0, options={"condition": {"patch": {"along": along}}})
    touched = 0.0
    while env.agents:
        _, _, _, _, infos = env.step({"human_0": np.zeros(4), "robot_0": bathing_robot(env, offset=offset)})
        touched += infos["robot_0"]["contact"]
        assert infos["robot_0"]["newly_cleaned"] == 0
    env.close()
    assert touched > 10  # it did rub the arm, 15 cm from the patch centre


def test_patch_grid_in_the_forearm_frame():
    from assistive_marl.envs.bed_bathing_v0 import patch_points

    points = patch_points(0.5)
    assert points.shape == (36, 3)
    radius = np.linalg.norm(points[:, :2], axis=1)
    np.testing.assert_allclose(radius, 0.03)  # on the forearm's skin
    assert np.ptp(points[:, 2]) == pytest.approx(0.10)  # 10 cm along
    angles = np.degrees(np.arctan2(points[:, 1], points[:, 0]))
    assert angles.max() - angles.min() == pytest.approx(150.0)
