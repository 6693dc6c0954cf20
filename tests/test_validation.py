"""Bad input is refused with a ValueError naming what was wrong, and leaves the env usable."""

import math
import shutil
import subprocess
import sys

import numpy as np
import pytest

import assistive_marl
from conftest import zero_actions

ITCH = "ItchScratching-v0"
REACHER = "AssistiveReacher-v0"


def bad_action_cases(env):
    good = zero_actions(env)
    dim_r = env.action_space("robot_0").shape[0]
    return [
        ({**good, "robot_0": np.zeros(dim_r + 1)}, r"robot_0.*shape \(%d,\)" % dim_r),
        ({**good, "human_0": np.zeros((1, env.human_action_dim))}, r"human_0.*shape"),
        ({**good, "robot_0": np.full(dim_r, np.nan)}, r"robot_0.*finite"),
        ({**good, "human_0": np.array([math.inf] + [0.0] * (env.human_action_dim - 1))}, r"human_0.*finite"),
        ({**good, "robot_1": np.zeros(dim_r)}, r"unknown agent 'robot_1'"),
        ({"human_0": good["human_0"]}, r"missing action for agent 'robot_0'"),
        ({**good, "robot_0": "fast"}, r"robot_0"),
        ([1, 2], r"expected a dict"),
    ]


def test_bad_actions_refused_and_env_unchanged(env_id):
    env = assistive_marl.make(env_id)
    twin = assistive_marl.make(env_id)
    env.reset(seed=3)
    twin.reset(seed=3)
    for actions, pattern in bad_action_cases(env):
        with pytest.raises(ValueError, match=pattern):
            env.step(actions)
    assert env.step_count == 0
    # the refused steps changed nothing: the next good step matches a twin that never saw them
    rng = np.random.default_rng(0)
    action = {a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.possible_agents}
    obs, rew, *_ = env.step(action)
    obs_twin, rew_twin, *_ = twin.step(action)
    for agent in env.possible_agents:
        np.testing.assert_array_equal(obs[agent], obs_twin[agent])
    assert rew == rew_twin
    env.close()
    twin.close()


def test_out_of_range_actions_are_clipped(env_id):
    env = assistive_marl.make(env_id)
    twin = assistive_marl.make(env_id)
    env.reset(seed=1)
    twin.reset(seed=1)
    big = {a: np.full(env.action_space(a).shape, 5.0) for a in env.possible_agents}
    ones = {a: np.ones(env.action_space(a).shape) for a in env.possible_agents}
    obs, *_ = env.step(big)
    obs_twin, *_ = twin.step(ones)
    np.testing.assert_array_equal(obs["robot_0"], obs_twin["robot_0"])
    env.close()
    twin.close()


@pytest.mark.parametrize(
    "env_id, condition, pattern",
    [
        (ITCH, {"itch": {"limb": "foot"}}, r"itch\.limb.*'upper', 'fore'"),
        (ITCH, {"itch": {"along": 1.5}}, r"itch\.along.*\[0.0, 1.0\]"),
        (ITCH, {"itch": {"around": float("nan")}}, r"itch\.around"),
        (ITCH, {"itch": {"side": 0.1}}, r"unknown condition key 'itch\.side'"),
        (ITCH, {"itchy": 1}, r"unknown condition key 'itchy'.*human_action_penalty"),
        (ITCH, {"human_action_penalty": -1.0}, r"human_action_penalty.*\[0.0, 100.0\]"),
        (ITCH, {"itch": 0.3}, r"condition key 'itch': expected a dict"),
        (REACHER, {"goal_angle": 7.0}, r"goal_angle"),
        (REACHER, {"goal_angle": "north"}, r"goal_angle.*number"),
        (REACHER, {"goal": 1.0}, r"unknown condition key 'goal'"),
        ("BedBathing-v0", {"patch": {"along": 0.95}}, r"patch\.along.*\[0.2, 0.8\]"),
        ("BedBathing-v0", {"patch": {"centre": 0.5}}, r"unknown condition key 'patch\.centre'"),
    ],
)
def test_bad_conditions_refused(env_id, condition, pattern):
    env = assistive_marl.make(env_id)
    env.reset(seed=0)
    before = env.condition
    with pytest.raises(ValueError, match=pattern):
        env.reset(seed=1, options={"condition": condition})
    assert env.condition == before  # the refused reset changed nothing
    env.step(zero_actions(env))  # and the episode goes on
    env.close()


def test_condition_given_and_partial(env_id):
    env = assistive_marl.make(env_id)
    # the task vectors the env pages document: itch (forearm 0/1, along, cos around, sin around),
    # bathing (along), reacher (cos, sin of the goal angle)
    if env_id == ITCH:
        given = {"itch": {"limb": "upper", "along": 0.25, "around": 1.0}, "human_action_penalty": 0.5}
        task = [0.0, 0.25, math.cos(1.0), math.sin(1.0)]
    elif env_id == "BedBathing-v0":
        given = {"patch": {"along": 0.4}, "human_action_penalty": 0.5}
        task = [0.4]
    else:
        given = {"goal_angle": 1.0, "human_action_penalty": 0.5}
        task = [math.cos(1.0), math.sin(1.0)]
    _, info = env.reset(seed=0, options={"condition": given})
    assert env.condition == given
    np.testing.assert_allclose(info["robot_0"]["task"], task, rtol=0, atol=1e-7)  # float32 of the documented vector
    _, info_partial = env.reset(seed=0, options={"condition": {"human_action_penalty": 2.0}})
    assert env.condition["human_action_penalty"] == 2.0
    # the penalty given is the one charged: -C_H * 0.05 * |a_H| with |a_H| = 1 -> -2.0 * 0.05 = -0.1
    unit = np.full(env.human_action_dim, 1.0 / math.sqrt(env.human_action_dim))
    _, _, _, _, stepped = env.step({**zero_actions(env), "human_0": unit})
    assert stepped["human_0"]["reward_human_action"] == pytest.approx(-0.1, rel=1e-9)
    # a partial condition leaves the random stream of the rest as with none
    _, info_none = env.reset(seed=0)
    np.testing.assert_array_equal(info_partial["robot_0"]["task"], info_none["robot_0"]["task"])
    env.close()


def test_make_errors():
    with pytest.raises(ValueError, match=r"unknown env id 'Nope-v0'.*ItchScratching-v0"):
        assistive_marl.make("Nope-v0")
    with pytest.raises(ValueError, match=r"speed.*accepted arguments"):
        assistive_marl.make(ITCH, speed=2)
    with pytest.raises(ValueError, match="render_mode"):
        assistive_marl.make(ITCH, render_mode="video")
    with pytest.raises(ValueError, match="max_steps"):
        assistive_marl.make(REACHER, max_steps=0)


def test_unknown_agent_in_space_lookup(env):
    with pytest.raises(ValueError, match=r"unknown agent 'human_1'"):
        env.action_space("human_1")


def test_refused_reset_keeps_random_stream(env_id):
    env = assistive_marl.make(env_id)
    twin = assistive_marl.make(env_id)
    env.reset(seed=5)
    twin.reset(seed=5)
    with pytest.raises(ValueError):
        env.reset(options={"condition": {"human_action_penalty": math.inf}})
    _, info = env.reset()
    _, info_twin = twin.reset()
    np.testing.assert_array_equal(info["robot_0"]["task"], info_twin["robot_0"]["task"])
    env.close()
    twin.close()


@pytest.mark.parametrize("name, value", [("scratch_bonus", float("nan")), ("force_limit", -1.0), ("robot_max_delta", "big")])
def test_bad_constructor_parameters(name, value):
    with pytest.raises(ValueError, match=rf"{name}: expected a finite number >= 0"):
        assistive_marl.make(ITCH, **{name: value})


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the X display check is Linux's")
def test_human_render_without_a_display_is_a_clear_error(monkeypatch):
    # PyBullet's GUI ends the whole process when there is no X server; the env refuses before that
    monkeypatch.delenv("DISPLAY", raising=False)
    with pytest.raises(RuntimeError, match="DISPLAY is not set"):
        assistive_marl.make("AssistiveReacher-v1", render_mode="human")


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="needs xvfb-run for a display")
def test_a_second_gui_in_one_process_is_a_clear_error():
    code = (
        "import copy, assistive_marl\n"
        "env = assistive_marl.make('AssistiveReacher-v1', render_mode='human')\n"
        "env.reset(seed=0)\n"
        "for make_other in (lambda: copy.deepcopy(env), lambda: assistive_marl.make('ItchScratching-v0', render_mode='human')):\n"
        "    try:\n"
        "        make_other()\n"
        "    except RuntimeError as err:\n"
        "        print('refused:', err)\n"
        "env.step({a: env.action_space(a).sample() * 0 for a in env.agents})\n"
        "print('first still steps')\n"
    )
    out = subprocess.run(["xvfb-run", "-a", sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.count("refused: render_mode='human': PyBullet opens one GUI per process") == 2, out.stdout
    assert "first still steps" in out.stdout
