"""Third-party trainers on the project's envs, run for a short budget, checked for learning."""

import os
import runpy

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_sb3_ppo_robot_beats_the_zero_robot_on_the_reacher():
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("torch")
    example = runpy.run_path(os.path.join(ROOT, "examples", "sb3_robot.py"))
    result = example["main"](["--steps", "30000", "--seed", "0", "--episodes", "20"])
    # measured on the development machine: PPO -39.2 against the still arm's -52.6
    assert result["ppo_return"] > result["zero_return"] + 5.0, result
