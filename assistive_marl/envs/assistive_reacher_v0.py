"""AssistiveReacher-v0: a planar arm carries a human to a goal that only the human knows.

PALM's toy task, on PyBullet. A 2-link planar robot arm (links 0.45 m, base at the origin) and a
human, a 1 kg puck that moves in the plane under its own force. A goal disc lies on a circle of
radius 0.3 m around the human's start point (0, 0.5) m; only the human knows where. The human alone
moves slowly (heavy damping, weak force); while the robot's hand touches the human (centres closer
than 0.09 m) the human holds on, a spring-damper that carries it along with the hand (and that
holds it still when the hand stays still: the human cannot pull free). So the task
needs the two together: an active human (low action penalty) pulls towards the goal and the robot
can read the pull from the human's offset; a passive one (high penalty) leaves the work, and the
guessing, to the robot. No body collides (the scene is a plane without obstacles), so one
``stepSimulation`` of two substeps does each 0.1 s env step.

## Agents

| agent | role |
|---|---|
| `human_0` | knows the goal; pushes itself in the plane |
| `robot_0` | 2-link arm; never sees the goal (unless `robot_observes_task=True`) |

## Action spaces (Box [-1, 1], float32)

| agent | index | meaning | scale |
|---|---|---|---|
| human_0 | 0-1 | force on the human, x and y, against a drag of `human_damping` (5 N s/m) | `human_max_force` N (default 0.25) |
| robot_0 | 0-1 | joint position deltas of shoulder and elbow | `robot_max_delta` rad per step (default 0.1) |

## Observation spaces (Box, float32)

human_0 (10):

| index | meaning | unit |
|---|---|---|
| 0-1 | human position x, y | m |
| 2-3 | human velocity x, y | m/s |
| 4-5 | robot hand position x, y | m |
| 6 | contact (hand holds the human) | 0/1 |
| 7 | time, step / max_steps | 1 |
| 8-9 | goal position x, y (task block) | m |

robot_0 (8, or 10 with `robot_observes_task=True`):

| index | meaning | unit |
|---|---|---|
| 0-1 | joint angles shoulder, elbow | rad |
| 2-3 | human position x, y | m |
| 4-5 | robot hand position x, y | m |
| 6 | contact | 0/1 |
| 7 | time, step / max_steps | 1 |
| 8-9 | goal position x, y (only with `robot_observes_task`) | m |

## Rewards (both agents get the same)

| info key | term | argument |
|---|---|---|
| `reward_distance` | -`distance_weight` * distance(human, goal) | `distance_weight=1.0` |
| `reward_hand_distance` | -`hand_distance_weight` * distance(robot hand, human) | `hand_distance_weight=1.0` |
| `reward_goal` | +`goal_bonus` while human and hand are both within `goal_radius` of the goal | `goal_bonus=1.0`, `goal_radius=0.05` |
| `reward_human_action` | -C_H * `action_cost_scale` * norm(a_H) | condition `human_action_penalty`, `action_cost_scale=0.05` |
| `reward_robot_action` | -C_R * `action_cost_scale` * norm(a_R) | `robot_action_penalty=1.0` |

`task_reward` = `reward_distance` + `reward_hand_distance` + `reward_goal`. The hand term shapes
the "together" part of the goal (stay with the human): without it, co-optimization settles on a
human that walks alone; with a hand-to-goal term instead, on a robot that waits at the goal. Other infos: `task` (cos, sin of the goal angle),
`contact`, `goal_distance` (human to goal, m), `at_goal` (0/1, the goal-bonus condition).

## Condition

| key | values | meaning |
|---|---|---|
| `goal_angle` | [0, 2 pi] rad | where the goal lies on the circle |
| `human_action_penalty` | [0, 100], default draw U[0, 5] | C_H, how much the human dislikes effort |

## Episode

Starts with the human at (0, 0.5) m and the hand at about (0.25, 0.5) m (both with up to 1 cm of
noise from the env's RNG, the arm with up to 0.02 rad); truncated after `max_steps` (100) steps of
0.1 s; never terminates.

## Version history

- v0: first release.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import pybullet as p

from assistive_marl.conditions import Interval
from assistive_marl.core import AssistiveEnv, env_functions
from assistive_marl.physics import clip, joint_positions, norm, visual_body

__all__ = ["AssistiveReacherEnv", "parallel_env", "env"]

LINK_LENGTH = 0.45
HAND_RADIUS = 0.03
HUMAN_RADIUS = 0.05
HUMAN_MASS = 1.0
GOAL_CENTRE = np.array((0.0, 0.5))
GOAL_CIRCLE_RADIUS = 0.3
CONTACT_DISTANCE = HUMAN_RADIUS + HAND_RADIUS + 0.01
ROBOT_REST = np.array((0.3994, 2.3427))  # hand at (0, 0.35): 0.15 m below the human
ENV_DT = 0.1
SUBSTEPS = 2
ARM_JOINTS = [0, 1]
HAND_LINK = 2
HEIGHT = 0.05  # everything moves in the plane z = HEIGHT


class AssistiveReacherEnv(AssistiveEnv):
    metadata = {**AssistiveEnv.metadata, "name": "assistive_reacher_v0", "render_fps": int(1 / ENV_DT)}
    env_id = "AssistiveReacher-v0"
    condition_schema = {
        "goal_angle": Interval(0.0, 2 * np.pi, doc="angle of the goal on the circle around the start, rad"),
        "human_action_penalty": Interval(0.0, 100.0, 0.0, 5.0, doc="C_H, weight of the human's action cost"),
    }
    human_action_dim = 2
    robot_action_dim = 2
    task_dim = 2
    task_obs_dim = 2
    human_core_obs_dim = 8
    robot_core_obs_dim = 8
    task_terms = ("distance", "hand_distance", "goal")
    info_extras = ("contact", "goal_distance", "at_goal")
    task_metric = ("together_at_goal", "at_goal", "any")
    episode_metrics = {"success": ("at_goal", "final"), "final_goal_distance": ("goal_distance", "final"),
                       "steps_at_goal": ("at_goal", "sum")}
    link_length = LINK_LENGTH  #: of both arm links, m (for scripted controllers)
    goal_blind_reference = "grab and hold: reach for the human's observed position, hold still once holding it"

    def goal_blind_robot(self) -> np.ndarray:
        from assistive_marl.scripted import reacher_grab_and_hold

        return reacher_grab_and_hold(self)

    task_scalar_name = "goal angle (deg)"

    @classmethod
    def task_scalar(cls, task: np.ndarray) -> np.ndarray:
        """The goal's angle on its circle, in degrees (0-360) from the task vector (cos, sin)."""
        task = np.asarray(task)
        return np.degrees(np.arctan2(task[..., 1], task[..., 0])) % 360.0

    @classmethod
    def human_task_direction(cls, human_observation: np.ndarray) -> np.ndarray:
        """Human to goal (the task block, 8-9, minus the human's position, 0-1); zero on the goal disc
        (within 5 cm, the default ``goal_radius``), where the task is reached and no direction is left."""
        offset = human_observation[..., 8:10] - human_observation[..., 0:2]
        reached = np.linalg.norm(offset, axis=-1, keepdims=True) < 0.05
        return np.where(reached, 0.0, offset)

    @classmethod
    def task_hypotheses(cls, count: int) -> tuple[np.ndarray, np.ndarray]:
        """``count`` goals evenly around the whole circle (from angle 0): (cos, sin) and the goal's position."""
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"task_hypotheses: expected a positive int of task values, got {count!r}")
        angles = 2 * np.pi * np.arange(count) / count
        tasks = np.stack((np.cos(angles), np.sin(angles)), axis=-1)
        return tasks.astype(np.float32), (GOAL_CENTRE + GOAL_CIRCLE_RADIUS * tasks).astype(np.float32)

    @classmethod
    def human_core_from_robot(cls, robot_core: np.ndarray, previous_robot_core: np.ndarray | None) -> np.ndarray:
        """The human's position, hand, contact and time as the robot observes them; its velocity as the
        difference of its last two positions over the step (zero at the first step, where it starts at rest): the
        mean over the step's two substeps, within a quarter of the end's (3/4 of it from rest, closer as it steadies)."""
        robot_core = np.asarray(robot_core)
        position = robot_core[..., 2:4]
        velocity = (np.zeros_like(position) if previous_robot_core is None
                    else (position - np.asarray(previous_robot_core)[..., 2:4]) / ENV_DT)
        return np.concatenate((position, velocity, robot_core[..., 4:8]), axis=-1)

    @classmethod
    def task_rewards_of_hypotheses(cls, robot_core: np.ndarray, task_blocks: np.ndarray,
                                   parameters: Mapping[str, Any]) -> np.ndarray:
        """The three task terms of :meth:`_scene_rewards` at each goal position (the task block), from the human's
        and the hand's positions the robot observes after the step."""
        robot_core, goals = np.asarray(robot_core, dtype=np.float64), np.asarray(task_blocks, dtype=np.float64)
        human, hand = robot_core[:, None, 2:4], robot_core[:, None, 4:6]
        goal_distance = np.linalg.norm(human - goals[None], axis=-1)
        hand_goal = np.linalg.norm(hand - goals[None], axis=-1)
        at_goal = (goal_distance < parameters["goal_radius"]) & (hand_goal < parameters["goal_radius"])
        return (-parameters["distance_weight"] * goal_distance
                - parameters["hand_distance_weight"] * np.linalg.norm(hand - human, axis=-1)
                + parameters["goal_bonus"] * at_goal)

    #: nothing collides (every body is out of collision detection), so packed scenes step alone's bits
    packs_bit_exact = True

    def __init__(
        self,
        *,
        distance_weight: float = 1.0,
        hand_distance_weight: float = 1.0,
        goal_bonus: float = 1.0,
        goal_radius: float = 0.05,
        human_max_force: float = 0.25,
        human_damping: float = 5.0,
        grip_stiffness: float = 100.0,
        grip_damping: float = 10.0,
        robot_max_delta: float = 0.1,
        **common: Any,
    ) -> None:
        self._store_parameters(
            distance_weight=distance_weight,
            hand_distance_weight=hand_distance_weight,
            goal_bonus=goal_bonus,
            goal_radius=goal_radius,
            human_max_force=human_max_force,
            human_damping=human_damping,
            grip_stiffness=grip_stiffness,
            grip_damping=grip_damping,
            robot_max_delta=robot_max_delta,
        )
        super().__init__(**common)

    # ------------------------------------------------------------------ scene
    def _scene_build(self) -> None:
        cid = self._client
        self._configure_world(gravity=0.0, env_dt=ENV_DT, substeps=SUBSTEPS)
        visual_body(cid, p.GEOM_BOX, (0.93, 0.93, 0.9, 1), (0, 0.35, -0.01), halfExtents=[0.9, 0.75, 0.01])
        # Capsules are built along z: turn them to lie along each link's x axis, from joint to tip.
        along_x = p.getQuaternionFromEuler((0, np.pi / 2, 0))
        centre = [LINK_LENGTH / 2, 0, 0]
        link = p.createCollisionShape(
            p.GEOM_CAPSULE, radius=0.02, height=LINK_LENGTH, collisionFramePosition=centre,
            collisionFrameOrientation=along_x, physicsClientId=cid,
        )
        link_vis = p.createVisualShape(
            p.GEOM_CAPSULE, radius=0.02, length=LINK_LENGTH, visualFramePosition=centre,
            visualFrameOrientation=along_x, rgbaColor=[0.35, 0.45, 0.75, 1], physicsClientId=cid,
        )
        hand = p.createCollisionShape(p.GEOM_SPHERE, radius=HAND_RADIUS, physicsClientId=cid)
        hand_vis = p.createVisualShape(p.GEOM_SPHERE, radius=HAND_RADIUS, rgbaColor=[0.2, 0.25, 0.6, 1], physicsClientId=cid)
        self._robot = p.createMultiBody(
            baseMass=0,
            basePosition=[0, 0, HEIGHT],
            linkMasses=[1.0, 1.0, 0.1],
            linkCollisionShapeIndices=[link, link, hand],
            linkVisualShapeIndices=[link_vis, link_vis, hand_vis],
            linkPositions=[[0, 0, 0], [LINK_LENGTH, 0, 0], [LINK_LENGTH, 0, 0]],
            linkOrientations=[[0, 0, 0, 1]] * 3,
            linkInertialFramePositions=[[LINK_LENGTH / 2, 0, 0], [LINK_LENGTH / 2, 0, 0], [0, 0, 0]],
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 3,
            linkParentIndices=[0, 1, 2],
            linkJointTypes=[p.JOINT_REVOLUTE, p.JOINT_REVOLUTE, p.JOINT_FIXED],
            linkJointAxis=[[0, 0, 1]] * 3,
            physicsClientId=cid,
        )
        self._disable_collisions(self._robot, [-1, 0, 1, 2])
        self._limits = np.array([[-np.pi, np.pi], [-2.6, 2.6]])
        for j, (lo, hi) in zip(ARM_JOINTS, self._limits):
            p.changeDynamics(self._robot, j, jointLowerLimit=lo, jointUpperLimit=hi, physicsClientId=cid)

        human_col = p.createCollisionShape(p.GEOM_CYLINDER, radius=HUMAN_RADIUS, height=0.04, physicsClientId=cid)
        human_vis = p.createVisualShape(
            p.GEOM_CYLINDER, radius=HUMAN_RADIUS, length=0.04, rgbaColor=[0.9, 0.6, 0.45, 1], physicsClientId=cid
        )
        self._human = p.createMultiBody(
            baseMass=HUMAN_MASS,
            baseCollisionShapeIndex=human_col,
            baseVisualShapeIndex=human_vis,
            basePosition=[GOAL_CENTRE[0], GOAL_CENTRE[1], HEIGHT],
            physicsClientId=cid,
        )
        self._disable_collisions(self._human, [-1])
        p.changeDynamics(
            self._human, -1, linearDamping=0.0, angularDamping=0.99, physicsClientId=cid
        )
        self._goal_marker = visual_body(
            cid, p.GEOM_CYLINDER, (0.3, 0.8, 0.3, 0.8), (0, 0, 0.0), radius=self.goal_radius, length=0.005
        )
        self._goal = GOAL_CENTRE.copy()
        self._contact = False

    def _scene_task_vector(self, condition: dict[str, Any]) -> np.ndarray:
        angle = condition["goal_angle"]
        return np.array((np.cos(angle), np.sin(angle)), dtype=np.float32)

    def _scene_reset(self, condition: dict[str, Any], rng: np.random.Generator) -> None:
        cid = self._client
        self._goal = GOAL_CENTRE + GOAL_CIRCLE_RADIUS * self.task.astype(np.float64)
        p.resetBasePositionAndOrientation(
            self._goal_marker, [self._goal[0], self._goal[1], 0.001], [0, 0, 0, 1], physicsClientId=cid
        )
        start = GOAL_CENTRE + rng.uniform(-0.01, 0.01, size=2)
        p.resetBasePositionAndOrientation(self._human, [start[0], start[1], HEIGHT], [0, 0, 0, 1], physicsClientId=cid)
        p.resetBaseVelocity(self._human, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        q0 = ROBOT_REST + rng.uniform(-0.02, 0.02, size=2)
        for j, q in zip(ARM_JOINTS, q0):
            p.resetJointState(self._robot, j, q, 0.0, physicsClientId=cid)
        self._read_state()

    def _read_state(self) -> None:
        cid = self._client
        self._q = joint_positions(cid, self._robot, ARM_JOINTS)
        pos, _ = p.getBasePositionAndOrientation(self._human, physicsClientId=cid)
        vel, _ = p.getBaseVelocity(self._human, physicsClientId=cid)
        self._human_pos = np.array(pos[:2])
        self._human_vel = np.array(vel[:2])
        hand = p.getLinkState(self._robot, HAND_LINK, computeLinkVelocity=1, physicsClientId=cid)
        self._hand_pos = np.array(hand[0][:2])
        self._hand_vel = np.array(hand[6][:2])
        self._contact = bool(norm(self._hand_pos - self._human_pos) < CONTACT_DISTANCE)

    def _grip(self, human_action: np.ndarray, robot_action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The force on the human and the arm's joint deltas this step."""
        # The human's own force against viscous drag (explicit: Bullet's body damping is negligible here).
        force = self.human_max_force * human_action - self.human_damping * self._human_vel
        if self._contact:  # the human holds the robot's hand: a spring-damper between the two
            force = force + self.grip_stiffness * (self._hand_pos - self._human_pos)
            force = force + self.grip_damping * (self._hand_vel - self._human_vel)
        return force, self.robot_max_delta * robot_action

    def _scene_act(self, human_action: np.ndarray, robot_action: np.ndarray) -> None:
        cid = self._client
        force, delta = self._grip(human_action, robot_action)
        p.applyExternalForce(
            self._human, -1, [force[0], force[1], 0.0], [self._human_pos[0], self._human_pos[1], HEIGHT],
            p.WORLD_FRAME, physicsClientId=cid,
        )
        target = clip(self._q + delta, self._limits[:, 0], self._limits[:, 1])
        p.setJointMotorControlArray(
            self._robot, ARM_JOINTS, p.POSITION_CONTROL, targetPositions=target, forces=[50.0, 50.0], positionGains=[0.5, 0.5],
            physicsClientId=cid,
        )

    def _scene_sense(self) -> None:
        self._read_state()

    def _scene_observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        time = self.step_count / self.max_steps
        contact = float(self._contact)
        shared = np.concatenate((self._hand_pos, (contact, time)))
        human = np.concatenate((self._human_pos, self._human_vel, shared))
        robot = np.concatenate((self._q, self._human_pos, shared))
        return human, robot, self._goal

    def _scene_rewards(self) -> dict[str, float]:
        self._goal_distance = norm(self._human_pos - self._goal)
        hand_goal = norm(self._hand_pos - self._goal)
        self._at_goal = self._goal_distance < self.goal_radius and hand_goal < self.goal_radius
        hand_distance = norm(self._hand_pos - self._human_pos)
        return {
            "distance": -self.distance_weight * self._goal_distance,
            "hand_distance": -self.hand_distance_weight * hand_distance,
            "goal": self.goal_bonus * float(self._at_goal),
        }

    def _scene_infos(self) -> dict[str, float]:
        if self.step_count == 0:
            self._scene_rewards()
        return {
            "contact": float(self._contact),
            "goal_distance": self._goal_distance,
            "at_goal": float(self._at_goal),
        }

    def _scene_camera(self) -> tuple[list[float], float, float, float]:
        return [0.0, 0.4, 0.0], 1.6, 0.0, -89.0


parallel_env, env = env_functions(AssistiveReacherEnv)
