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

`task_reward` = `reward_distance` + `reward_scratch`. Other infos: `task` (the task vector),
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

from typing import Any

import numpy as np
import pybullet as p

from assistive_marl.conditions import Choice, Interval
from assistive_marl.core import env_functions
from assistive_marl.envs.arm_care import ARM_LINKS, HUMAN_ACTION_PENALTY, ArmCareEnv
from assistive_marl.envs.bodies import build_human_arm, load_tool_arm, surface_point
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
        self._robot = load_tool_arm(cid, ROBOT_BASE, ROBOT_BASE_YAW)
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
