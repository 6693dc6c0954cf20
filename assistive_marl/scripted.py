"""Scripted controllers: privileged demos, and goal-blind references for evaluation.

The privileged ones (``reacher_human``, ``reacher_robot``, ``itch_robot``, ``bathing_robot``) read
the env's true state (the goal, the itch), so they are not policies a learner could use; they show
that the tasks can be solved by the physics as built (``assistive-marl render``, physics tests).

The goal-blind references (``reacher_grab_and_hold``, ``arm_touch_nearest``; each env's
``goal_blind_robot``) read only what the robot observes, plus the fixed body geometry: the floor a
learner must beat to show that it reads the human, reported beside every results table.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pybullet as p

from assistive_marl.core import HUMAN, ROBOT, AssistiveEnv
from assistive_marl.physics import rotate

__all__ = ["reacher_human", "reacher_robot", "itch_robot", "bathing_robot", "demo_controller", "reacher_grab_and_hold",
           "arm_touch_nearest"]

Controller = Callable[[AssistiveEnv], dict[str, np.ndarray]]


def reacher_human(env: AssistiveEnv) -> np.ndarray:
    """Push towards the goal at full force, easing off within 5 cm."""
    offset = env._goal - env._human_pos
    distance = float(np.linalg.norm(offset))
    return offset / (distance + 1e-9) * min(1.0, distance * 20.0)


def _planar_ik(x: float, y: float, link: float) -> np.ndarray:
    cos_elbow = np.clip((x * x + y * y - 2 * link * link) / (2 * link * link), -1.0, 1.0)
    elbow = np.arccos(cos_elbow)
    shoulder = np.arctan2(y, x) - np.arctan2(link * np.sin(elbow), link + link * np.cos(elbow))
    return np.array((shoulder, elbow))


def reacher_robot(env: AssistiveEnv) -> np.ndarray:
    """Fetch the human, then carry it to the goal (knows the goal: an oracle)."""
    target = env._goal if env._contact else env._human_pos
    q = _planar_ik(float(target[0]), float(target[1]), env.link_length)
    return np.clip((q - env._q) / env.robot_max_delta, -1.0, 1.0)


def reacher_grab_and_hold(env: AssistiveEnv) -> np.ndarray:
    """Goal-blind: reach for the human's observed position; once holding it, hold still (zero action)."""
    if env._contact:
        return np.zeros(2)
    q = _planar_ik(float(env._human_pos[0]), float(env._human_pos[1]), env.link_length)
    return np.clip((q - env._q) / env.robot_max_delta, -1.0, 1.0)


def _nearest_on_segment(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    axis = end - start
    t = float(np.clip(np.dot(point - start, axis) / max(float(np.dot(axis, axis)), 1e-12), 0.0, 1.0))
    return start + t * axis


def arm_touch_nearest(env: AssistiveEnv, approach: float = 0.05) -> np.ndarray:
    """Goal-blind: bring the scratcher to the arm's surface point nearest to it (upper arm or forearm,
    from the observed elbow and wrist and the fixed shoulder), press there and stroke along the limb."""
    from assistive_marl.envs.arm_care import ARM_LINKS
    from assistive_marl.envs.bodies import FOREARM, UPPER_ARM

    cid = env._client
    shoulder = np.array(p.getLinkState(env._arm.body, ARM_LINKS[0], physicsClientId=cid)[4])
    tip = env._tool_tip
    best = None
    for start, end, radius in ((shoulder, env._elbow, UPPER_ARM["radius"]), (env._elbow, env._wrist, FOREARM["radius"])):
        on_axis = _nearest_on_segment(tip, start, end)
        gap = float(np.linalg.norm(tip - on_axis)) - radius
        if best is None or gap < best[0]:
            best = (gap, on_axis, radius, (end - start) / max(float(np.linalg.norm(end - start)), 1e-9))
    gap, on_axis, radius, axis = best
    outward = tip - on_axis
    outward = outward - np.dot(outward, axis) * axis
    outward = outward / max(float(np.linalg.norm(outward)), 1e-9)
    if gap > approach:
        target = on_axis + outward * (radius + 0.8 * approach)
    else:
        target = on_axis + outward * (radius + 0.004) + axis * 0.012 * np.sin(1.3 * env.step_count)
    q = p.calculateInverseKinematics(
        env._robot.body, env._robot.tool_link, list(target), maxNumIterations=50, physicsClientId=cid
    )
    return np.clip((np.asarray(q[:7]) - env._q_robot) / env.robot_max_delta, -1.0, 1.0)


def itch_robot(env: AssistiveEnv, approach_steps: int = 30) -> np.ndarray:
    """Bring the scratcher 6 cm above the itch along the skin normal, then stroke across it."""
    cid = env._client
    frame = p.getLinkState(env._arm.body, env._itch_link, physicsClientId=cid)[5]
    around = env.condition["itch"]["around"]
    normal = rotate(frame, (np.cos(around), np.sin(around), 0.0))
    axis = rotate(frame, (0.0, 0.0, 1.0))
    if env.step_count < approach_steps:
        target = env._itch + normal * 0.07
    else:
        target = env._itch + normal * 0.007 + axis * 0.012 * np.sin(1.3 * env.step_count)
    q = p.calculateInverseKinematics(
        env._robot.body, env._robot.tool_link, list(target), maxNumIterations=50, physicsClientId=cid
    )
    return np.clip((np.asarray(q[:7]) - env._q_robot) / env.robot_max_delta, -1.0, 1.0)


def bathing_robot(env: AssistiveEnv, approach_steps: int = 25, offset: float = 0.0) -> np.ndarray:
    """Lower the washcloth onto the patch centre (shifted ``offset`` m along the forearm), then wipe along it."""
    cid = env._client
    frame = env._fore_orientation
    up = rotate(frame, (1.0, 0.0, 0.0))  # around = 0: the top of the forearm
    axis = rotate(frame, (0.0, 0.0, 1.0))
    centre = env._centre - axis * offset
    radius = 0.025  # the washcloth's
    if env.step_count < approach_steps:
        target = centre + up * (radius + 0.06)
    else:
        target = centre + up * (radius - 0.008) + axis * 0.045 * np.sin(0.5 * (env.step_count - approach_steps))
    q = p.calculateInverseKinematics(
        env._robot.body, env._robot.tool_link, list(target), maxNumIterations=50, physicsClientId=cid
    )
    return np.clip((np.asarray(q[:7]) - env._q_robot) / env.robot_max_delta, -1.0, 1.0)


def demo_controller(env: AssistiveEnv) -> Controller:
    """A controller for both agents that shows the task being done, for rendering."""
    if env.env_id.startswith("AssistiveReacher-"):
        return lambda e: {HUMAN: reacher_human(e), ROBOT: reacher_robot(e)}
    if env.env_id == "ItchScratching-v0":
        return lambda e: {HUMAN: np.zeros(e.human_action_dim), ROBOT: itch_robot(e)}
    if env.env_id == "BedBathing-v0":
        return lambda e: {HUMAN: np.zeros(e.human_action_dim), ROBOT: bathing_robot(e)}
    raise ValueError(f"no demo controller for {env.env_id!r}")
