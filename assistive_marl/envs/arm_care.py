"""The shared middle of the arm-care envs (ItchScratching, BedBathing): a human's right arm and a
7-DoF iiwa holding a tool, both driven by joint-position deltas through position motors.

A subclass places the bodies (``_scene_build`` sets ``self._arm`` and ``self._robot``), says where
its target on the skin is (``_read_target``, called on every state read with the arm's link frames),
and what a step achieved (``_after_step``); this class resets the joints with noise, applies the
actions, reads the state in a few batched calls, and builds the observations both envs share.
"""

from __future__ import annotations

from typing import Any, ClassVar, Sequence

import numpy as np
import pybullet as p

from assistive_marl.conditions import Interval
from assistive_marl.core import AssistiveEnv
from assistive_marl.envs.bodies import HumanArm, ToolArm
from assistive_marl.physics import clip, joint_positions, rotate

__all__ = ["ArmCareEnv", "ARM_LINKS", "MOTOR_GAIN", "HUMAN_ACTION_PENALTY"]

#: Link frames read every step: upper arm (at the shoulder), forearm (at the elbow), hand (at the wrist).
ARM_LINKS = [2, 3, 4]
#: Gain 0.5 tracks ~92 % of a commanded delta within the step (Bullet's 0.1 default: ~35 %).
MOTOR_GAIN = 0.5
HUMAN_FORCE, ROBOT_FORCE = 100.0, 300.0
#: The arm-care envs' penalty field: valid in [0, 100], drawn from PALM's D3 span U[3, 4] by default.
HUMAN_ACTION_PENALTY = Interval(0.0, 100.0, 3.0, 4.0, doc="C_H, weight of the human's action cost")


class ArmCareEnv(AssistiveEnv):
    human_action_dim = 4
    robot_action_dim = 7
    human_core_obs_dim = 9
    robot_core_obs_dim = 25
    #: Rest poses the episodes start from (with noise of up to these amplitudes, rad).
    human_rest: ClassVar[np.ndarray] = np.zeros(4)
    robot_rest: ClassVar[np.ndarray] = np.zeros(7)
    human_noise: ClassVar[float] = 0.05
    robot_noise: ClassVar[float] = 0.02

    _arm: HumanArm
    _robot: ToolArm
    human_max_delta: float
    robot_max_delta: float
    #: A reset first breaks every contact pair of the robot and the arm (off by default: v0's frozen behaviour)
    reset_clears_contacts: bool

    def __init__(self, *, reset_clears_contacts: bool = False, **common: Any) -> None:
        if not isinstance(reset_clears_contacts, bool):
            raise ValueError(f"reset_clears_contacts: expected True or False, got {reset_clears_contacts!r}")
        self.reset_clears_contacts = reset_clears_contacts
        super().__init__(**common)

    # ------------------------------------------------------------------ hooks
    def _read_target(self, links: Sequence[tuple]) -> None:
        """Update the target's world state from the arm's link states (``ARM_LINKS`` order)."""
        raise NotImplementedError

    def _after_step(self) -> None:
        """Score what the step just simulated (contacts are in ``self._contacts``)."""
        raise NotImplementedError

    def _task_obs(self) -> np.ndarray:
        """The task block of the observations."""
        raise NotImplementedError

    # ------------------------------------------------------------------ shared mechanics
    def _reset_bodies(self, rng: np.random.Generator) -> None:
        cid = self._client
        if self.reset_clears_contacts:
            self._break_contacts()
        noise_h = rng.uniform(-self.human_noise, self.human_noise, 4)
        q_human = clip(self.human_rest + noise_h, self._arm.limits[:, 0], self._arm.limits[:, 1])
        q_robot = self.robot_rest + rng.uniform(-self.robot_noise, self.robot_noise, 7)
        p.resetJointStatesMultiDof(self._arm.body, self._arm.joints, [[q] for q in q_human], physicsClientId=cid)
        p.resetJointStatesMultiDof(self._robot.body, self._robot.joints, [[q] for q in q_robot], physicsClientId=cid)
        self._hold(self._arm.body, self._arm.joints, q_human, HUMAN_FORCE)
        self._hold(self._robot.body, self._robot.joints, q_robot, ROBOT_FORCE)
        p.performCollisionDetection(physicsClientId=cid)
        self._read_state()

    def _break_contacts(self) -> None:
        """Drop the contact manifolds of the moving bodies' pairs: Bullet keeps a touching pair's manifold,
        and the impulses it warm-starts the solver with, across a reset that only moves the bodies, so the
        episode after one that ended in contact would start from them. The robot and the arm go 50 m away
        (on opposite sides) for one collision pass, so that none of their pairs overlaps and each is
        removed, and come back; a first episode plays as without this (tested)."""
        cid = self._client
        poses = [(body, *p.getBasePositionAndOrientation(body, physicsClientId=cid)) for body in (self._robot.body, self._arm.body)]
        for away, (body, position, orientation) in zip((50.0, -50.0), poses):
            p.resetBasePositionAndOrientation(body, [position[0] + away, position[1], position[2]], orientation, physicsClientId=cid)
        p.performCollisionDetection(physicsClientId=cid)
        for body, position, orientation in poses:
            p.resetBasePositionAndOrientation(body, position, orientation, physicsClientId=cid)

    def _hold(self, body: int, joints: list[int], target: np.ndarray, force: float) -> None:
        p.setJointMotorControlArray(
            body, joints, p.POSITION_CONTROL, targetPositions=target, forces=[force] * len(joints),
            positionGains=[MOTOR_GAIN] * len(joints), physicsClientId=self._client,
        )

    def _read_state(self) -> None:
        cid = self._client
        self._q_human = joint_positions(cid, self._arm.body, self._arm.joints)
        self._q_robot = joint_positions(cid, self._robot.body, self._robot.joints)
        links = p.getLinkStates(self._arm.body, ARM_LINKS, physicsClientId=cid)
        self._elbow = np.array(links[1][4])
        self._wrist = np.array(links[2][4])
        tool = p.getLinkState(self._robot.body, self._robot.tool_link, physicsClientId=cid)
        self._tool_tip = np.array(tool[4])
        self._tool_axis = rotate(tool[5], (0.0, 0.0, 1.0))
        self._read_target(links)
        contacts = p.getContactPoints(self._robot.body, self._arm.body, self._robot.tool_link, physicsClientId=cid)
        self._contact_force = float(sum(c[9] for c in contacts))
        self._contacts = contacts

    def _scene_act(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        limits_h, limits_r = self._arm.limits, self._robot.limits
        human_target = clip(self._q_human + self.human_max_delta * human_action, limits_h[:, 0], limits_h[:, 1])
        robot_target = clip(self._q_robot + self.robot_max_delta * robot_action, limits_r[:, 0], limits_r[:, 1])
        self._hold(self._arm.body, self._arm.joints, human_target, HUMAN_FORCE)
        self._hold(self._robot.body, self._robot.joints, robot_target, ROBOT_FORCE)

    def _scene_sense(self) -> None:
        self._read_state()
        self._after_step()

    def _contact_infos(self) -> dict[str, float]:
        """The contact infos both arm-care envs report."""
        return {"contact": 1.0 if self._contacts else 0.0, "contact_force": self._contact_force}

    def _scene_observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        time = self.step_count / self.max_steps
        contact = 1.0 if self._contacts else 0.0
        human = np.concatenate((self._q_human, self._tool_tip, (contact, time)))
        robot = np.concatenate(
            (self._q_robot, self._tool_tip, self._tool_axis, self._q_human, self._elbow, self._wrist, (contact, time))
        )
        return human, robot, self._task_obs()
