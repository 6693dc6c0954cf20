"""The physics is real: scripted agents show the tasks work as their doc pages say."""

import numpy as np
import pytest

import assistive_marl
from assistive_marl.scripted import itch_robot, reacher_human, reacher_robot

ITCH_CONDITIONS = [
    {"limb": "fore", "along": 0.5, "around": 1.57},
    {"limb": "fore", "along": 0.3, "around": 0.0},
    {"limb": "upper", "along": 0.7, "around": 0.5},
]


def run_itch(condition, robot, seed=0):
    env = assistive_marl.make("ItchScratching-v0")
    env.reset(seed=seed, options={"condition": {"itch": condition}})
    total, info = 0.0, None
    while env.agents:
        action = robot(env)
        _, rewards, _, _, infos = env.step({"human_0": np.zeros(4), "robot_0": action})
        total += infos["robot_0"]["reward_scratch"]
        info = infos["robot_0"]
    env.close()
    return total, info


@pytest.mark.parametrize("condition", ITCH_CONDITIONS)
def test_scratching_the_itch_earns_bonuses(condition):
    bonus, info = run_itch(condition, itch_robot)
    assert info["scratches"] >= 1
    assert bonus == pytest.approx(5.0 * info["scratches"])
    assert info["tool_itch_distance"] < 0.05


@pytest.mark.parametrize("condition", ITCH_CONDITIONS)
def test_staying_away_earns_nothing(condition):
    bonus, info = run_itch(condition, lambda env: np.zeros(7))
    assert bonus == 0.0 and info["scratches"] == 0 and info["contact"] == 0.0


def test_scratching_elsewhere_earns_nothing():
    """Touching the arm 10 cm from the itch is contact, not a scratch."""
    env = assistive_marl.make("ItchScratching-v0")
    far_itch = {"limb": "fore", "along": 0.9, "around": 1.57}
    env.reset(seed=0, options={"condition": {"itch": {"limb": "fore", "along": 0.5, "around": 1.57}}})
    touched = False
    while env.agents:
        action = itch_robot(env)  # aims at along=0.5 ...
        _, _, _, _, infos = env.step({"human_0": np.zeros(4), "robot_0": action})
        touched |= infos["robot_0"]["contact"] > 0
    env.close()
    assert touched
    # ... which, with the itch placed at along=0.9 (10 cm further), scores nothing
    env = assistive_marl.make("ItchScratching-v0")
    env.reset(seed=0, options={"condition": {"itch": far_itch}})
    target = assistive_marl.make("ItchScratching-v0")
    target.reset(seed=0, options={"condition": {"itch": {"limb": "fore", "along": 0.5, "around": 1.57}}})
    scratches = 0.0
    while env.agents:
        action = itch_robot(target)
        target.step({"human_0": np.zeros(4), "robot_0": action})
        _, _, _, _, infos = env.step({"human_0": np.zeros(4), "robot_0": action})
        scratches = infos["robot_0"]["scratches"]
    assert scratches == 0
    env.close()
    target.close()


def test_human_moving_arm_changes_robot_observation():
    still, moving = (assistive_marl.make("ItchScratching-v0") for _ in range(2))
    still.reset(seed=0)
    moving.reset(seed=0)
    for _ in range(5):
        o_still, *_ = still.step({"human_0": np.zeros(4), "robot_0": np.zeros(7)})
        o_moving, *_ = moving.step({"human_0": np.array([0.0, -1.0, 0.0, 1.0]), "robot_0": np.zeros(7)})
    robot_still, robot_moving = o_still["robot_0"], o_moving["robot_0"]
    assert np.abs(robot_moving[13:17] - robot_still[13:17]).max() > 0.1  # human joint angles
    assert np.linalg.norm(robot_moving[20:23] - robot_still[20:23]) > 0.05  # wrist position, m
    np.testing.assert_allclose(robot_moving[:7], robot_still[:7], atol=1e-3)  # robot's own joints
    still.close()
    moving.close()


@pytest.mark.parametrize(
    "env_id, first, second, observed",
    [
        # the human's observation ends with the task vector (forearm 0/1, along, cos, sin of around)
        (
            "ItchScratching-v0",
            {"itch": {"limb": "fore", "along": 0.2, "around": 0.0}, "human_action_penalty": 3.5},
            {"itch": {"limb": "upper", "along": 0.9, "around": 3.0}, "human_action_penalty": 3.5},
            ([1.0, 0.2, 1.0, 0.0], [0.0, 0.9, np.cos(3.0), np.sin(3.0)]),
        ),
        # ... with the goal position: (0, 0.5) + 0.3 (cos, sin) of the goal angle
        ("AssistiveReacher-v0", {"goal_angle": 0.0, "human_action_penalty": 1.0}, {"goal_angle": 3.0, "human_action_penalty": 1.0},
         ([0.3, 0.5], [0.3 * np.cos(3.0), 0.5 + 0.3 * np.sin(3.0)])),
        # ... with the patch's fraction along the forearm
        ("BedBathing-v0", {"patch": {"along": 0.25}, "human_action_penalty": 3.5}, {"patch": {"along": 0.75}, "human_action_penalty": 3.5},
         ([0.25], [0.75])),
    ],
)
def test_robot_observation_carries_nothing_of_the_task(env_id, first, second, observed):
    env = assistive_marl.make(env_id)
    o1, _ = env.reset(seed=4, options={"condition": first})
    o2, _ = env.reset(seed=4, options={"condition": second})
    np.testing.assert_array_equal(o1["robot_0"], o2["robot_0"])
    for obs, expected in zip((o1, o2), observed):  # the task reaches the human, as documented
        np.testing.assert_allclose(obs["human_0"][-len(expected):], expected, rtol=0, atol=1e-6)
    env.close()


def park_hand(env):
    """Move the robot's hand off the goal disc (a still hand in the human's path would hold it)."""
    from assistive_marl.envs.assistive_reacher_v0 import LINK_LENGTH
    from assistive_marl.scripted import _planar_ik

    return np.clip((_planar_ik(0.5, 0.05, LINK_LENGTH) - env._q) / env.robot_max_delta, -1, 1)


def reacher_steps_to_goal(angle, helped, env_id="AssistiveReacher-v0"):
    env = assistive_marl.make(env_id)
    env.reset(seed=0, options={"condition": {"goal_angle": angle, "human_action_penalty": 0.0}})
    for step in range(1, env.max_steps + 1):
        robot = reacher_robot(env) if helped else park_hand(env)
        _, _, _, _, infos = env.step({"human_0": reacher_human(env), "robot_0": robot})
        if infos["robot_0"]["goal_distance"] < 0.05:
            env.close()
            return step
    env.close()
    return None


@pytest.mark.parametrize("angle", [0.0, 1.57, 3.14, 4.5])
def test_reacher_human_alone_slow_faster_with_robot(angle):
    alone = reacher_steps_to_goal(angle, helped=False)
    helped = reacher_steps_to_goal(angle, helped=True)
    assert alone is not None and alone >= 35  # ~0.3 m at the human's own ~5 cm/s
    assert helped is not None and helped <= alone / 2


@pytest.mark.parametrize("env_id", ["AssistiveReacher-v0", "AssistiveReacher-v1"])
def test_reacher_goal_bonus_needs_both(env_id):
    env = assistive_marl.make(env_id)
    env.reset(seed=0, options={"condition": {"goal_angle": 1.0, "human_action_penalty": 0.0}})
    bonus_alone = 0.0
    while env.agents:
        _, _, _, _, infos = env.step({"human_0": reacher_human(env), "robot_0": park_hand(env)})
        bonus_alone += infos["robot_0"]["reward_goal"]
    env.reset(seed=0, options={"condition": {"goal_angle": 1.0, "human_action_penalty": 0.0}})
    bonus_together = 0.0
    while env.agents:
        _, _, _, _, infos = env.step({"human_0": reacher_human(env), "robot_0": reacher_robot(env)})
        bonus_together += infos["robot_0"]["reward_goal"]
    env.close()
    assert bonus_alone == 0.0
    assert bonus_together > 20


@pytest.mark.parametrize("env_id", ["AssistiveReacher-v0", "AssistiveReacher-v1"])
def test_robot_carries_a_passive_human(env_id):
    """With the human doing nothing, the robot alone can deliver it (the high-penalty case)."""
    env = assistive_marl.make(env_id)
    env.reset(seed=0, options={"condition": {"goal_angle": 2.0, "human_action_penalty": 5.0}})
    while env.agents:
        _, _, _, _, infos = env.step({"human_0": np.zeros(2), "robot_0": reacher_robot(env)})
    env.close()
    assert infos["robot_0"]["goal_distance"] < 0.05 and infos["robot_0"]["at_goal"] == 1.0


def test_human_action_cost_scales_with_penalty():
    env = assistive_marl.make("AssistiveReacher-v0")
    costs = []
    for penalty in (1.0, 4.0):
        env.reset(seed=0, options={"condition": {"human_action_penalty": penalty}})
        _, _, _, _, infos = env.step({"human_0": np.array([0.6, 0.8]), "robot_0": np.zeros(2)})
        costs.append(infos["human_0"]["reward_human_action"])
    env.close()
    assert costs[0] == pytest.approx(-1.0 * 0.05 * 1.0)  # C_H * scale * |a|, |a| = 1
    assert costs[1] == pytest.approx(4 * costs[0])


def _grab(env, steps=30):
    from assistive_marl.envs.assistive_reacher_v0 import LINK_LENGTH
    from assistive_marl.scripted import _planar_ik

    for _ in range(steps):
        q = _planar_ik(*env._human_pos, LINK_LENGTH)
        env.step({"human_0": np.zeros(2), "robot_0": np.clip((q - env._q) / env.robot_max_delta, -1, 1)})
    assert env._contact


@pytest.mark.parametrize("push", [(1.0, 0.0), (0.0, 1.0), (-0.7, -0.7), (0.6, -0.8)])
def test_reacher_v1_human_force_moves_the_held_pair(push):
    """v1: held by a still robot, the human's push moves both the human and the hand where it pushes."""
    push = np.array(push)
    env = assistive_marl.make("AssistiveReacher-v1")
    env.reset(seed=0, options={"condition": {"goal_angle": 0.0, "human_action_penalty": 0.0}})
    _grab(env)
    human0, hand0 = env._human_pos.copy(), env._hand_pos.copy()
    for _ in range(15):
        env.step({"human_0": push, "robot_0": np.zeros(2)})
    assert env._contact
    moved_human, moved_hand = env._human_pos - human0, env._hand_pos - hand0
    for moved in (moved_human, moved_hand):
        assert np.dot(moved, push) / np.linalg.norm(push) > 0.02  # > 2 cm along the push
        assert np.dot(moved, push) / (np.linalg.norm(moved) * np.linalg.norm(push)) > 0.9  # and in its direction
    offset = env._human_pos - env._hand_pos  # the grip stretches toward the push: a robot can read it
    assert np.dot(offset, push) / np.linalg.norm(offset) > 0.9 * np.linalg.norm(push)
    env.close()


def test_reacher_v0_pair_barely_moves_under_the_human():
    """The v0 defect that v1 fixes: the stiff grip holds a pushing human within millimetres."""
    env = assistive_marl.make("AssistiveReacher-v0")
    env.reset(seed=0, options={"condition": {"goal_angle": 0.0, "human_action_penalty": 0.0}})
    _grab(env)
    hand0 = env._hand_pos.copy()
    for _ in range(15):
        env.step({"human_0": np.array([1.0, 0.0]), "robot_0": np.zeros(2)})
    assert np.linalg.norm(env._hand_pos - hand0) < 0.005
    assert np.linalg.norm(env._human_pos - env._hand_pos) < 0.005
    env.close()


@pytest.mark.parametrize("angle", [0.0, 1.57, 3.14, 4.5])
def test_reacher_v1_human_reaches_the_goal_alone_in_15_to_20_steps(angle):
    alone = reacher_steps_to_goal(angle, helped=False, env_id="AssistiveReacher-v1")
    helped = reacher_steps_to_goal(angle, helped=True, env_id="AssistiveReacher-v1")
    assert alone is not None and 12 <= alone <= 20  # ~0.3 m at ~0.2 m/s
    assert helped is not None and helped <= 20


@pytest.mark.parametrize("env_id", ["AssistiveReacher-v1", "ItchScratching-v0"])
def test_goal_blind_robot_ignores_the_task(env_id):
    """The goal-blind reference acts the same for two conditions that differ only in the task."""
    conditions = {
        "AssistiveReacher-v1": ({"goal_angle": 0.5}, {"goal_angle": 3.5}),
        "ItchScratching-v0": ({"itch": {"limb": "fore", "along": 0.3, "around": 0.0}},
                              {"itch": {"limb": "upper", "along": 0.7, "around": 2.0}}),
    }[env_id]
    traces = []
    for task in conditions:
        env = assistive_marl.make(env_id)
        env.reset(seed=3, options={"condition": {**task, "human_action_penalty": 3.0}})
        actions = []
        for _ in range(20):
            action = env.goal_blind_robot()
            actions.append(action)
            env.step({"human_0": np.zeros(env.human_action_dim), "robot_0": action})
        env.close()
        traces.append(np.array(actions))
    np.testing.assert_allclose(traces[0], traces[1], atol=1e-9)
    assert np.abs(traces[0]).max() > 0.1  # and it does act
