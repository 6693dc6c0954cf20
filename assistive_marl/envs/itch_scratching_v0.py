"""ItchScratching-v0: a robot with a scratcher finds and scratches an itch that only the human feels.

A seated human (torso and head as static shapes) moves a right arm with a 3-DoF shoulder and an
elbow (see ``assistive_marl.envs.bodies``). A 7-DoF KUKA LBR iiwa from ``pybullet_data``, on a
pedestal to the human's front right, holds a 12 cm scratcher. The itch is a point on the skin of
the upper arm or the forearm; the human observes it, the robot never does (unless
``robot_observes_task=True``). The robot scratches when its tool touches the skin near the itch,
gently and with a stroke that has moved since the last scratch; the human can help by presenting
the itch, or by holding still, depending on how much effort costs it. Each env step is 0.1 s of
physics in 4 substeps.

## Agents

| agent | role |
|---|---|
| `human_0` | feels the itch; moves its right arm |
| `robot_0` | 7-DoF arm with a scratcher; never sees the itch (unless `robot_observes_task=True`) |

## Action spaces (Box [-1, 1], float32)

| agent | index | meaning | scale |
|---|---|---|---|
| human_0 | 0-3 | joint position deltas: shoulder about x, shoulder about y, humeral rotation, elbow | `human_max_delta` rad per step (default 0.05) |
| robot_0 | 0-6 | joint position deltas of the iiwa's joints 1-7 | `robot_max_delta` rad per step (default 0.05) |

Targets are clipped to the joint limits and tracked by position motors.

## Observation spaces (Box, float32)

human_0 (16):

| index | meaning | unit |
|---|---|---|
| 0-3 | arm joint angles | rad |
| 4-6 | scratcher tip position | m |
| 7 | contact (tool touches the human's arm) | 0/1 |
| 8 | time, step / max_steps | 1 |
| 9-11 | itch position, world frame (task block) | m |
| 12-15 | task vector: limb is forearm (0/1), along, cos(around), sin(around) (task block) | 1 |

robot_0 (25, or 32 with `robot_observes_task=True`):

| index | meaning | unit |
|---|---|---|
| 0-6 | robot joint angles | rad |
| 7-9 | scratcher tip position | m |
| 10-12 | scratcher axis (unit vector, flange to tip) | 1 |
| 13-16 | human arm joint angles | rad |
| 17-19 | human elbow position | m |
| 20-22 | human wrist position | m |
| 23 | contact (tool touches the human's arm) | 0/1 |
| 24 | time, step / max_steps | 1 |
| 25-31 | the task block, as for the human (only with `robot_observes_task`) | m, 1 |

Positions are in the world frame, origin on the floor under the human's seat, x forward, z up.

## Rewards (both agents get the same)

| info key | term | argument |
|---|---|---|
| `reward_distance` | -`distance_weight` * distance(tool tip, itch) | `distance_weight=1.0` |
| `reward_scratch` | +`scratch_bonus` when the tool touches the arm within `scratch_radius` of the itch, the contact point has moved more than `scratch_move` since the last scratch, and the normal force is under `force_limit` | `scratch_bonus=5.0`, `scratch_radius=0.025`, `scratch_move=0.01`, `force_limit=10.0` |
| `reward_human_action` | -C_H * `action_cost_scale` * norm(a_H) | condition `human_action_penalty`, `action_cost_scale=0.05` |
| `reward_robot_action` | -C_R * `action_cost_scale` * norm(a_R) | `robot_action_penalty=1.0` |

`task_reward` = `reward_distance` + `reward_scratch`. For a robot that reads the itch from the shared reward,
`task_rewards_of_hypotheses` gives the distance term at hypothesized itches (`task_hypotheses`) from the robot's
observation alone (its joint angles, elbow and wrist place them on the arm), and `task_bonus_of_hypotheses` where
the scratch bonus was possible (the tool touching the arm near the itch); nothing of the env's behaviour depends on
them. Other infos: `task` (the task vector),
`contact`, `contact_force` (N, total normal force of tool on arm), `tool_itch_distance` (m),
`scratched` (0/1 this step), `scratches` (count this episode).

## Condition

| key | values | meaning |
|---|---|---|
| `itch.limb` | "upper" or "fore" | which limb itches |
| `itch.along` | [0, 1] | fraction of the limb's length from its proximal joint (shoulder, elbow) |
| `itch.around` | [0, 2 pi] rad | angle about the limb's axis, 0 = the limb frame's +x (front, arm hanging) |
| `human_action_penalty` | [0, 100], default draw U[3, 4] | C_H, how much the human dislikes effort |

## Episode

Starts with the arm in a rest pose (upper arm forward and down, elbow bent, forearm forward) and the
robot's tool about 20 cm from the arm, with up to 0.05 rad (human) and 0.02 rad (robot) of joint noise
from the env's RNG; truncated after `max_steps` (100) steps; never terminates.

With `reset_clears_contacts=True` (default False: v0 as released) a reset first breaks the robot's and
the arm's contact pairs, so that an episode does not start from the contact manifolds, and the solver impulses
they warm-start, that the one before left: v0 keeps them, so there an episode after one that ended in
contact can differ from its first step by about 1e-3 (docs/reliability.md). A first episode plays the
same either way.

## Version history

- v0: first release.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
import pybullet as p

from assistive_marl.conditions import Choice, Interval
from assistive_marl.core import env_functions
from assistive_marl.envs.arm_care import ARM_LINKS, HUMAN_ACTION_PENALTY, ArmCareEnv
from assistive_marl.envs.bodies import FOREARM, UPPER_ARM, WRIST_GAP, build_human_arm, load_tool_arm, surface_point
from assistive_marl.physics import norm, rotate, static_body, visual_body

__all__ = ["ItchScratchingEnv", "parallel_env", "env"]

ENV_DT = 0.1
SUBSTEPS = 4
SHOULDER = np.array((0.0, -0.21, 1.0))
HUMAN_REST = np.array((-0.1, -0.6, 0.0, -1.2))
ROBOT_BASE = np.array((0.45, -0.8, 0.5))
ROBOT_BASE_YAW = np.pi / 2
ROBOT_REST = np.array((0.185, 0.005, 0.284, -2.095, 0.048, 0.678, 0.604))  # tool tip at (0.25, -0.42, 0.86)
FAR = np.full(3, 1e3)
TOOL_LENGTH, TOOL_RADIUS = 0.12, 0.012  # the scratcher (load_tool_arm's capsule)
LIMBS = (UPPER_ARM, FOREARM)  # by the task vector's limb flag: 0, 1


def _arm_rotations(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[B, 3, 3] world orientations of the upper arm's and the forearm's link frames from the arm's joint angles
    [B, 4] (build_human_arm's chain: about x, y, the upper arm's z, then the elbow's y; the base unrotated)."""
    def about(axis: int, angle: np.ndarray) -> np.ndarray:
        c, s = np.cos(angle), np.sin(angle)
        out = np.zeros((len(angle), 3, 3))
        i, j = [k for k in range(3) if k != axis]
        out[:, axis, axis] = 1.0
        out[:, i, i], out[:, j, j] = c, c
        sign = -1.0 if axis == 1 else 1.0  # y's rotation has its sines the other way round
        out[:, i, j], out[:, j, i] = -s * sign, s * sign
        return out

    upper = about(0, angles[:, 0]) @ about(1, angles[:, 1]) @ about(2, angles[:, 2])
    return upper, upper @ about(1, angles[:, 3])


def _surface_points(limb: dict[str, float], tasks: np.ndarray) -> np.ndarray:
    """[K, 3]: surface_point on ``limb`` for each task vector's (along, cos, sin) [K, 4], in the limb's frame."""
    tasks = np.asarray(tasks, dtype=np.float64)
    around = np.arctan2(tasks[:, 3], tasks[:, 2])
    return np.stack((limb["radius"] * np.cos(around), limb["radius"] * np.sin(around), -tasks[:, 1] * limb["length"]), -1)


def _aligned(rotation: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """[B, 3, 3]: ``rotation`` turned by the least rotation that takes its z axis onto ``axis`` [B, 3]."""
    target = axis / np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
    z = rotation[:, :, 2]
    cross, cos = np.cross(z, target), np.einsum("bi,bi->b", z, target)
    skew = np.zeros_like(rotation)
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -cross[:, 2], cross[:, 1], -cross[:, 0]
    skew = skew - skew.transpose(0, 2, 1)
    turn = np.eye(3)[None] + skew + skew @ skew / np.maximum(1.0 + cos, 1e-9)[:, None, None]  # Rodrigues, z -> target
    return turn @ rotation


def _segment_distance(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """[B, K]: the distance of points [B, K, 3] from the segments [B, 3] -> [B, 3]."""
    direction = end - start
    length2 = np.maximum(np.einsum("bi,bi->b", direction, direction), 1e-12)
    along = np.clip(np.einsum("bki,bi->bk", points - start[:, None], direction) / length2[:, None], 0.0, 1.0)
    return np.linalg.norm(points - (start[:, None] + along[..., None] * direction[:, None]), axis=-1)


class ItchScratchingEnv(ArmCareEnv):
    metadata = {**ArmCareEnv.metadata, "name": "itch_scratching_v0", "render_fps": int(1 / ENV_DT)}
    env_id = "ItchScratching-v0"
    condition_schema = {
        "itch": {
            "limb": Choice(("upper", "fore"), doc="which limb itches"),
            "along": Interval(0.0, 1.0, doc="fraction of the limb's length from its proximal joint"),
            "around": Interval(0.0, 2 * np.pi, doc="angle about the limb's axis, rad"),
        },
        "human_action_penalty": HUMAN_ACTION_PENALTY,
    }
    task_dim = 4
    task_obs_dim = 7
    human_rest = HUMAN_REST
    robot_rest = ROBOT_REST
    task_terms = ("distance", "scratch")
    info_extras = ("contact", "contact_force", "tool_itch_distance", "scratched", "scratches")
    task_metric = ("scratches", "scratches", "final")
    episode_metrics = {"scratches": ("scratches", "final"), "final_tool_itch_distance": ("tool_itch_distance", "final"),
                       "scratched_steps": ("scratched", "sum")}
    goal_blind_reference = "touch the nearest point: press the scratcher onto the arm's nearest surface point and stroke there"

    def goal_blind_robot(self) -> np.ndarray:
        from assistive_marl.scripted import arm_touch_nearest

        return arm_touch_nearest(self)

    def __init__(
        self,
        *,
        distance_weight: float = 1.0,
        scratch_bonus: float = 5.0,
        scratch_radius: float = 0.025,
        scratch_move: float = 0.01,
        force_limit: float = 10.0,
        human_max_delta: float = 0.05,
        robot_max_delta: float = 0.05,
        **common: Any,
    ) -> None:
        self._store_parameters(
            distance_weight=distance_weight,
            scratch_bonus=scratch_bonus,
            scratch_radius=scratch_radius,
            scratch_move=scratch_move,
            force_limit=force_limit,
            human_max_delta=human_max_delta,
            robot_max_delta=robot_max_delta,
        )
        super().__init__(**common)

    # ------------------------------------------------------------------ scene
    def _scene_build(self) -> None:
        cid = self._client
        self._configure_world(gravity=9.81, env_dt=ENV_DT, substeps=SUBSTEPS)
        cloth = (0.3, 0.4, 0.55, 1.0)
        static_body(cid, p.GEOM_BOX, (0.55, 0.4, 0.3, 1), (-0.05, 0, 0.22), halfExtents=[0.25, 0.25, 0.22])
        self._torso = static_body(cid, p.GEOM_BOX, cloth, (0.0, 0.0, 0.72), halfExtents=[0.1, 0.17, 0.28])
        self._head = static_body(cid, p.GEOM_SPHERE, (0.92, 0.72, 0.6, 1), (0.0, 0.0, 1.14), radius=0.1)
        static_body(cid, p.GEOM_CYLINDER, (0.5, 0.5, 0.5, 1), (*ROBOT_BASE[:2], ROBOT_BASE[2] / 2),
                    radius=0.12, length=float(ROBOT_BASE[2]))
        self._arm = build_human_arm(cid, SHOULDER)
        for static in (self._torso, self._head):  # the arm's joint limits keep it off the body
            for link in range(-1, 5):
                p.setCollisionFilterPair(self._arm.body, static, link, -1, 0, physicsClientId=cid)
        self._robot = load_tool_arm(cid, ROBOT_BASE, ROBOT_BASE_YAW, tool_length=TOOL_LENGTH, tool_radius=TOOL_RADIUS)
        self._itch_marker = visual_body(cid, p.GEOM_SPHERE, (0.9, 0.1, 0.1, 1), (0, 0, -1), radius=0.012)
        self._itch_local = np.zeros(3)
        self._itch_link = 3
        self._last_scratch = FAR.copy()
        self._scratches = 0
        self._scratched = False

    task_scalar_name = "itch: limb + along (upper arm 0-1, forearm 1-2)"

    @classmethod
    def task_scalar(cls, task: np.ndarray) -> np.ndarray:
        """The itch's place from shoulder to hand: its fraction along its limb, plus 1 on the forearm."""
        task = np.asarray(task)
        return task[..., 0] + task[..., 1]

    @classmethod
    def task_hypotheses(cls, count: int) -> tuple[np.ndarray, np.ndarray]:
        """About ``count`` itches over both limbs' whole skin: per limb n x n points (n = floor(sqrt(count / 2))),
        along [0, 1] in n steps and around the limb in n from angle 0: (task vectors, task blocks with the itch's
        world position with the arm at rest; the reward reader places them on the arm as it moves)."""
        if isinstance(count, bool) or not isinstance(count, int) or count < 2:
            raise ValueError(f"task_hypotheses: expected an int of at least 2 task values, got {count!r}")
        n = max(1, int(np.sqrt(count / 2)))
        along, around = np.meshgrid(np.linspace(0.0, 1.0, n), 2 * np.pi * np.arange(n) / n, indexing="ij")
        along, around = along.ravel(), around.ravel()
        tasks = np.concatenate([np.stack((np.full_like(along, flag), along, np.cos(around), np.sin(around)), -1)
                                for flag in (0.0, 1.0)])
        places = cls._itches(cls.arm_at_rest(), tasks)[0]
        return tasks.astype(np.float32), np.concatenate((places, tasks), axis=-1).astype(np.float32)

    @classmethod
    def arm_at_rest(cls) -> np.ndarray:
        """[1, robot_core_obs_dim]: a robot observation whose arm (joint angles, elbow, wrist) is at rest, the rest zero."""
        upper, fore = _arm_rotations(HUMAN_REST[None])
        elbow = SHOULDER + upper[0] @ np.array((0.0, 0.0, -UPPER_ARM["length"]))
        wrist = elbow + fore[0] @ np.array((0.0, 0.0, -FOREARM["length"] - WRIST_GAP))
        return np.concatenate((np.zeros(13), HUMAN_REST, elbow, wrist, np.zeros(2)))[None]

    @classmethod
    def _itches(cls, robot_core: np.ndarray, tasks: np.ndarray) -> np.ndarray:
        """[B, K, 3]: the world position of each task vector's itch [K, 4] on the arm the robot observes [B, obs].

        Each limb's frame as the env reads it: from the shoulder and the observed elbow (the forearm: the observed elbow
        and wrist), its axis along the limb, turned about it as the joint angles' forward kinematics turns it. (The link
        frames the env reads lag its joint angles by up to a substep of motion: the angles alone miss the itch by up to
        some 9 mm on a moving forearm, this by under 2 mm.)"""
        core = np.asarray(robot_core, dtype=np.float64)
        elbow, wrist = core[:, 17:20], core[:, 20:23]
        frames = _arm_rotations(core[:, 13:17])
        places = []
        for rotation, origin, end, limb in zip(frames, (np.broadcast_to(SHOULDER, elbow.shape), elbow), (elbow, wrist), LIMBS):
            rotation = _aligned(rotation, origin - end)  # the limb runs along its frame's -z
            local = _surface_points(limb, tasks)
            places.append(origin[:, None] + np.einsum("bij,kj->bki", rotation, local))
        return np.where((np.asarray(tasks)[:, 0] > 0.5)[None, :, None], places[1], places[0])

    @classmethod
    def task_rewards_of_hypotheses(cls, robot_core: np.ndarray, task_blocks: np.ndarray,
                                   parameters: Mapping[str, Any]) -> np.ndarray:
        """The distance term at each hypothesized itch (the block's task vector), placed on the arm by the joint
        angles, elbow and wrist the robot observes (:meth:`_itches`); the scratch bonus, which depends on where the
        tool touches the skin and how hard, is :meth:`task_bonus_of_hypotheses`."""
        core = np.asarray(robot_core, dtype=np.float64)
        itches = cls._itches(core, np.asarray(task_blocks, dtype=np.float64)[:, 3:])
        return -parameters["distance_weight"] * np.linalg.norm(itches - core[:, None, 7:10], axis=-1)

    @classmethod
    def task_bonus_of_hypotheses(cls, robot_core: np.ndarray, task_blocks: np.ndarray,
                                 parameters: Mapping[str, Any]) -> tuple[float, np.ndarray]:
        """The scratch bonus, possible where the tool touches the arm (the robot's contact flag) within
        ``scratch_radius`` of the itch: the scratcher's capsule, from its tip back along its axis, near enough."""
        core = np.asarray(robot_core, dtype=np.float64)
        touching = core[:, 23] > 0.5
        possible = np.zeros((len(core), len(task_blocks)), dtype=bool)
        if touching.any():  # the itches placed only for the scenes in contact
            touch = core[touching]
            itches = cls._itches(touch, np.asarray(task_blocks, dtype=np.float64)[:, 3:])
            tip, axis = touch[:, 7:10], touch[:, 10:13]
            reach = parameters["scratch_radius"] + TOOL_RADIUS + 0.005  # the contact point on the tool's skin, some press
            possible[touching] = _segment_distance(itches, tip - TOOL_LENGTH * axis, tip) < reach
        return float(parameters["scratch_bonus"]), possible

    def _scene_task_vector(self, condition: dict[str, Any]) -> np.ndarray:
        itch = condition["itch"]
        fore = 1.0 if itch["limb"] == "fore" else 0.0
        return np.array((fore, itch["along"], np.cos(itch["around"]), np.sin(itch["around"])), dtype=np.float32)

    def _scene_reset(self, condition: dict[str, Any], rng: np.random.Generator) -> None:
        itch = condition["itch"]
        link, length, radius = self._arm.limbs[itch["limb"]]
        self._itch_link = link
        self._itch_local = surface_point(length, radius, itch["along"], itch["around"])
        self._last_scratch = FAR.copy()
        self._scratches = 0
        self._scratched = False
        self._reset_bodies(rng)

    def _read_target(self, links) -> None:
        origin, orientation = links[self._itch_link - ARM_LINKS[0]][4:6]
        self._itch = np.asarray(origin) + rotate(orientation, self._itch_local)
        self._tool_itch_distance = norm(self._tool_tip - self._itch)

    def _after_step(self) -> None:
        self._scratched = self._scratch()

    def _scratch(self) -> bool:
        """A scratch: a gentle touch near the itch by a stroke that moved since the last scratch."""
        if not self._contacts or self._contact_force >= self.force_limit:
            return False
        for contact in self._contacts:
            point = np.asarray(contact[6])  # on the human
            if norm(point - self._itch) < self.scratch_radius:
                if norm(point - self._last_scratch) > self.scratch_move:
                    self._last_scratch = point
                    self._scratches += 1
                    return True
        return False

    def _task_obs(self) -> np.ndarray:
        return np.concatenate((self._itch, self.task))

    def _scene_rewards(self) -> dict[str, float]:
        return {"distance": -self.distance_weight * self._tool_itch_distance, "scratch": self.scratch_bonus * float(self._scratched)}

    def _scene_infos(self) -> dict[str, float]:
        return {
            **self._contact_infos(),
            "tool_itch_distance": self._tool_itch_distance,
            "scratched": float(self._scratched),
            "scratches": float(self._scratches),
        }

    def _scene_before_render(self) -> None:
        p.resetBasePositionAndOrientation(self._itch_marker, list(self._itch), [0, 0, 0, 1], physicsClientId=self._client)

    def _scene_camera(self) -> tuple[list[float], float, float, float]:
        return [0.25, -0.35, 0.8], 1.3, -30.0, -45.0


parallel_env, env = env_functions(ItchScratchingEnv)
