"""BedBathing-v0: a robot with a washcloth finds and washes a patch on the forearm that only the human knows.

The paper's section F. A human lies on a bed tilted at the head (torso, head and legs as static
shapes on the mattress) and moves a right arm with a 3-DoF shoulder and an elbow (see
``assistive_marl.envs.bodies``), lying along the body. A 7-DoF KUKA LBR iiwa from ``pybullet_data``
on a nightstand beside the bed holds a washcloth (a 6 cm pad of radius 2.5 cm). The patch to clean
is 10 cm along and 150 degrees around the right forearm, centred on its top at a fraction
``patch.along`` of the forearm's length: a grid of 6 x 6 points held in the forearm's frame. A point
is cleaned when the washcloth touches the skin within ``clean_radius`` of it with a positive normal
force. The cleaned set lives in numpy arrays, computed from the contacts: no physics body per point
(Assistive Gym's bathing re-poses one body per point every substep and runs at about 92 steps/s).
Each env step is 0.1 s of physics in 4 substeps; the horizon is 100 steps, as for itch scratching
(a wipe across the patch takes about 10 steps; 100 leaves room to find it). The arm rests on the
mattress held by its motors and collides only with the robot, not with the bed or the body (a
resting contact every substep would cost a quarter of the step; the joint limits keep the arm
beside the body).

## Agents

| agent | role |
|---|---|
| `human_0` | knows where the patch is; moves its right arm |
| `robot_0` | 7-DoF arm with a washcloth; never sees the patch (unless `robot_observes_task=True`) |

## Action spaces (Box [-1, 1], float32)

| agent | index | meaning | scale |
|---|---|---|---|
| human_0 | 0-3 | joint position deltas: shoulder about x, shoulder about y, humeral rotation, elbow | `human_max_delta` rad per step (default 0.05) |
| robot_0 | 0-6 | joint position deltas of the iiwa's joints 1-7 | `robot_max_delta` rad per step (default 0.05) |

## Observation spaces (Box, float32)

human_0 (13):

| index | meaning | unit |
|---|---|---|
| 0-3 | arm joint angles | rad |
| 4-6 | washcloth centre position | m |
| 7 | contact (washcloth touches the arm) | 0/1 |
| 8 | time, step / max_steps | 1 |
| 9-11 | patch centre, world frame (task block) | m |
| 12 | patch centre as a fraction of the forearm's length (task block) | 1 |

robot_0 (25, or 29 with `robot_observes_task=True`): as in ItchScratching-v0 (robot joints 0-6,
washcloth position 7-9 and axis 10-12, human joints 13-16, elbow 17-19, wrist 20-22, contact 23,
time 24), then the task block (only with `robot_observes_task`).

Positions are in the world frame: origin on the floor, x from the head towards the feet, z up; the
human's right side (and the robot) towards -y.

## Rewards (both agents get the same)

| info key | term | argument |
|---|---|---|
| `reward_clean` | +`clean_weight` per point newly cleaned this step | `clean_weight=1.0`, `clean_radius=0.03` |
| `reward_distance` | -`distance_weight` * distance(washcloth, patch centre) | `distance_weight=1.0` |
| `reward_human_action` | -C_H * `action_cost_scale` * norm(a_H) | condition `human_action_penalty`, `action_cost_scale=0.05` |
| `reward_robot_action` | -C_R * `action_cost_scale` * norm(a_R) | `robot_action_penalty=1.0` |

`task_reward` = `reward_clean` + `reward_distance`. Other infos: `task` (the patch centre's
fraction along the forearm), `contact`, `contact_force` (N), `tool_patch_distance` (m),
`newly_cleaned` (points this step), `cleaned_fraction` (of the patch's 36 points).

## Condition

| key | values | meaning |
|---|---|---|
| `patch.along` | [0.2, 0.8] | the patch centre's fraction of the forearm's length from the elbow |
| `human_action_penalty` | [0, 100], default draw U[3, 4] | C_H, how much the human dislikes effort |

## Episode

Starts with the arm lying along the body, the elbow a little bent, and the washcloth about 18 cm
above the forearm, with up to 0.05 rad (human) and 0.02 rad (robot) of joint noise from the env's
RNG; no point is clean; truncated after `max_steps` (100) steps; never terminates.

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

from assistive_marl.conditions import Interval
from assistive_marl.core import env_functions
from assistive_marl.envs.arm_care import ARM_LINKS, HUMAN_ACTION_PENALTY, ArmCareEnv
from assistive_marl.envs.bodies import FOREARM, build_human_arm, load_tool_arm, surface_point
from assistive_marl.physics import norm, rotate, static_body, visual_body

__all__ = ["BedBathingEnv", "parallel_env", "env"]

ENV_DT = 0.1
SUBSTEPS = 4
SHOULDER = np.array((-0.08, -0.22, 0.64))
#: The arm's base turned so that "hanging" (-z of its links) points along the body towards the feet
#: (+x), and around = 0 (the links' +x) faces the ceiling.
ARM_ORIENTATION = p.getQuaternionFromEuler((0.0, -np.pi / 2, 0.0))
HUMAN_REST = np.array((0.0, 0.0, 0.0, -0.3))
ROBOT_BASE = np.array((0.35, -0.75, 0.45))
ROBOT_BASE_YAW = np.pi / 2
ROBOT_REST = np.array((0.066, 0.301, 0.005, -1.882, -0.002, 0.959, -1.498))  # cloth 18 cm above the forearm
FORE_LINK = 3
PATCH_ALONG, PATCH_AROUND = 6, 6
PATCH_LENGTH = 0.10  # m along the forearm
PATCH_ARC = np.deg2rad(150.0)


def patch_points(centre_along: float) -> np.ndarray:
    """The patch's points [36, 3] in the forearm's frame, centred on the top at ``centre_along``."""
    half = PATCH_LENGTH / 2 / FOREARM["length"]
    alongs = np.linspace(centre_along - half, centre_along + half, PATCH_ALONG)
    arounds = np.linspace(-PATCH_ARC / 2, PATCH_ARC / 2, PATCH_AROUND)
    return np.array([surface_point(FOREARM["length"], FOREARM["radius"], a, b) for a in alongs for b in arounds])


class BedBathingEnv(ArmCareEnv):
    metadata = {**ArmCareEnv.metadata, "name": "bed_bathing_v0", "render_fps": int(1 / ENV_DT)}
    env_id = "BedBathing-v0"
    condition_schema = {
        "patch": {"along": Interval(0.2, 0.8, doc="patch centre, fraction of the forearm's length from the elbow")},
        "human_action_penalty": HUMAN_ACTION_PENALTY,
    }
    task_dim = 1
    task_obs_dim = 4
    human_rest = HUMAN_REST
    robot_rest = ROBOT_REST
    task_terms = ("clean", "distance")
    info_extras = ("contact", "contact_force", "tool_patch_distance", "newly_cleaned", "cleaned_fraction")
    task_metric = ("cleaned_fraction", "cleaned_fraction", "final")
    episode_metrics = {"cleaned_fraction": ("cleaned_fraction", "final"), "newly_cleaned": ("newly_cleaned", "sum")}

    def __init__(
        self,
        *,
        clean_weight: float = 1.0,
        clean_radius: float = 0.03,
        distance_weight: float = 1.0,
        human_max_delta: float = 0.05,
        robot_max_delta: float = 0.05,
        **common: Any,
    ) -> None:
        self._store_parameters(
            clean_weight=clean_weight,
            clean_radius=clean_radius,
            distance_weight=distance_weight,
            human_max_delta=human_max_delta,
            robot_max_delta=robot_max_delta,
        )
        super().__init__(**common)

    # ------------------------------------------------------------------ scene
    def _scene_build(self) -> None:
        cid = self._client
        self._configure_world(gravity=9.81, env_dt=ENV_DT, substeps=SUBSTEPS)
        sheet, gown, skin = (0.85, 0.88, 0.92, 1), (0.45, 0.6, 0.75, 1), (0.92, 0.72, 0.6, 1)
        mattress = static_body(cid, p.GEOM_BOX, sheet, (0.45, 0.0, 0.45), halfExtents=[0.85, 0.45, 0.1])
        tilt = p.getQuaternionFromEuler((0.0, -np.deg2rad(30.0), 0.0))
        backrest = static_body(cid, p.GEOM_BOX, sheet, (-0.55, 0.0, 0.62), tilt, halfExtents=[0.25, 0.45, 0.05])
        torso = static_body(cid, p.GEOM_BOX, gown, (0.08, 0.0, 0.64), halfExtents=[0.28, 0.17, 0.09])
        head = static_body(cid, p.GEOM_SPHERE, skin, (-0.36, 0.0, 0.8), radius=0.1)
        legs = static_body(cid, p.GEOM_BOX, gown, (0.85, 0.0, 0.62), halfExtents=[0.45, 0.15, 0.07])
        static_body(cid, p.GEOM_BOX, (0.55, 0.4, 0.3, 1), (*ROBOT_BASE[:2], ROBOT_BASE[2] / 2),
                    halfExtents=[0.2, 0.2, float(ROBOT_BASE[2]) / 2])
        self._arm = build_human_arm(cid, SHOULDER, ARM_ORIENTATION)
        # The arm rests on the mattress beside the body, held by its motors: it collides with neither
        # (a resting contact every substep would cost a quarter of the step), only with the robot.
        for static in (torso, head, legs, mattress, backrest):
            for link in range(-1, 5):
                p.setCollisionFilterPair(self._arm.body, static, link, -1, 0, physicsClientId=cid)
        self._robot = load_tool_arm(cid, ROBOT_BASE, ROBOT_BASE_YAW, tool_length=0.06, tool_radius=0.025,
                                    tool_rgba=(0.95, 0.95, 0.8, 1.0))
        self._patch_marker = visual_body(cid, p.GEOM_SPHERE, (0.2, 0.5, 0.9, 1), (0, 0, -1), radius=0.01)
        self._points_local = patch_points(0.5)
        self._centre_local = surface_point(FOREARM["length"], FOREARM["radius"], 0.5, 0.0)
        self._cleaned = np.zeros(len(self._points_local), dtype=bool)
        self._newly = 0

    task_scalar_name = "patch along the arm"

    def _scene_task_vector(self, condition: dict[str, Any]) -> np.ndarray:
        return np.array((condition["patch"]["along"],), dtype=np.float32)

    def _scene_reset(self, condition: dict[str, Any], rng: np.random.Generator) -> None:
        along = condition["patch"]["along"]
        self._points_local = patch_points(along)
        self._centre_local = surface_point(FOREARM["length"], FOREARM["radius"], along, 0.0)
        self._cleaned = np.zeros(len(self._points_local), dtype=bool)
        self._newly = 0
        self._reset_bodies(rng)

    def _read_target(self, links) -> None:
        self._fore_origin, self._fore_orientation = links[FORE_LINK - ARM_LINKS[0]][4:6]
        self._centre = np.asarray(self._fore_origin) + rotate(self._fore_orientation, self._centre_local)
        self._tool_patch_distance = norm(self._tool_tip - self._centre)

    def _after_step(self) -> None:
        """Clean the points near any contact that presses (positive normal force); the rest stay."""
        self._newly = 0
        pressing = [c[6] for c in self._contacts if c[9] > 0.0 and c[4] == FORE_LINK]
        if not pressing:
            return
        rotation = np.asarray(p.getMatrixFromQuaternion(self._fore_orientation)).reshape(3, 3)
        points = self._points_local @ rotation.T + np.asarray(self._fore_origin)
        contacts = np.asarray(pressing)
        near = (np.linalg.norm(points[:, None, :] - contacts[None, :, :], axis=-1) < self.clean_radius).any(axis=1)
        fresh = near & ~self._cleaned
        self._newly = int(fresh.sum())
        self._cleaned |= fresh

    def _task_obs(self) -> np.ndarray:
        return np.concatenate((self._centre, self.task))

    def _scene_rewards(self) -> dict[str, float]:
        return {"clean": self.clean_weight * self._newly, "distance": -self.distance_weight * self._tool_patch_distance}

    def _scene_infos(self) -> dict[str, float]:
        return {
            **self._contact_infos(),
            "tool_patch_distance": self._tool_patch_distance,
            "newly_cleaned": float(self._newly),
            "cleaned_fraction": float(self._cleaned.mean()),
        }

    def _scene_before_render(self) -> None:
        p.resetBasePositionAndOrientation(self._patch_marker, list(self._centre), [0, 0, 0, 1], physicsClientId=self._client)

    def _scene_camera(self) -> tuple[list[float], float, float, float]:
        return [0.25, -0.3, 0.65], 1.4, -20.0, -40.0


parallel_env, env = env_functions(BedBathingEnv)
