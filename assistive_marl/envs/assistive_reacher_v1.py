"""AssistiveReacher-v1: a compliant arm and a human whose own push moves the pair toward its goal.

PALM's toy task, on PyBullet, with the physics of v0 changed so that the human's actions carry its
goal. A 2-link planar robot arm (links 0.45 m, base at the origin) and a human, a 1 kg puck that
moves in the plane under its own force against drag. A goal disc lies on a circle of radius 0.3 m
around the human's start point (0, 0.5) m; only the human knows where. While the robot's hand
touches the human (centres closer than 0.09 m) the human holds on: a soft spring-damper
(`grip_stiffness`, 15 N/m) between hand and human, and the hand is admittance-controlled, so the
grip's pull on the hand moves the arm too (`hand_compliance` m per N each step, through the arm's
Jacobian). So a pushing human visibly leads: at full force it stretches the grip by several
centimetres in the direction of its goal and drags the hand along, and a robot that reads the
offset can carry it there. Alone the human needs 15-20 steps to the goal (0.2 m/s); the goal
bonus needs the hand there too, and a robot that does not follow loses the hand-distance term. A low action penalty gives a human that
leads; a high one a human that lets itself be carried (and whose goal the robot cannot read).
No body collides (the scene is a plane without obstacles), so one ``stepSimulation`` of two
substeps does each 0.1 s env step.

## Agents

| agent | role |
|---|---|
| `human_0` | knows the goal; pushes itself in the plane |
| `robot_0` | 2-link arm; never sees the goal (unless `robot_observes_task=True`) |

## Action spaces (Box [-1, 1], float32)

| agent | index | meaning | scale |
|---|---|---|---|
| human_0 | 0-1 | force on the human, x and y, against a drag of `human_damping` (5 N s/m) | `human_max_force` N (default 1.0) |
| robot_0 | 0-1 | joint position deltas of shoulder and elbow (added to the admittance's yield) | `robot_max_delta` rad per step (default 0.1) |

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

`task_reward` = `reward_distance` + `reward_hand_distance` + `reward_goal` (the hand term shapes
the "together" part, as in v0). Other infos: `task` (cos, sin of the goal angle), `contact`,
`goal_distance` (human to goal, m), `at_goal` (0/1, the goal-bonus condition).

## Condition

| key | values | meaning |
|---|---|---|
| `goal_angle` | [0, 2 pi] rad | where the goal lies on the circle |
| `human_action_penalty` | [0, 100], default draw U[0, 5] | C_H, how much the human dislikes effort |

## Episode

Starts with the human at (0, 0.5) m and the hand at about (0, 0.35) m (both with up to 1 cm of
noise from the env's RNG, the arm with up to 0.02 rad); truncated after `max_steps` (100) steps of
0.1 s; never terminates.

## Version history

- v1: the human's force moves the held pair. In v0 the grip was stiff (100 N/m) and the human weak
  (0.25 N): held, the human's push moved it by at most a few millimetres, so its action bought
  nothing but its cost and co-optimization settled on humans whose actions were an arbitrary code
  for the training goals (goal decoding R^2 -0.03 on held-out goals). v1 has a soft grip (15 N/m,
  damping 3), an admittance-controlled hand (`hand_compliance` 0.02 m/N per step) and a human of
  1 N, so pushing toward the goal pays. Chosen by co-optimizing one C_H = 0.5 run each (250
  iterations x 64 scenes, goals from the whole circle): with 0.5 N and 0.01 m/N the humans' actions
  decoded the held-out goals (R^2 0.99) but pointed toward them with a cosine of only 0.32 / 0.53
  (train / test goals); 1 N and 0.02 m/N gave 0.88 / 0.92 (and 1 N with a drag of 8 N s/m 0.72 / 0.65). Scene, observations, rewards and condition as in v0.
- v0: first release (kept registered and unchanged).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from assistive_marl.core import env_functions
from assistive_marl.envs.assistive_reacher_v0 import LINK_LENGTH, AssistiveReacherEnv as _ReacherV0

__all__ = ["AssistiveReacherV1Env", "parallel_env", "env"]


class AssistiveReacherV1Env(_ReacherV0):
    metadata = {**_ReacherV0.metadata, "name": "assistive_reacher_v1"}
    env_id = "AssistiveReacher-v1"

    def __init__(
        self,
        *,
        distance_weight: float = 1.0,
        hand_distance_weight: float = 1.0,
        goal_bonus: float = 1.0,
        goal_radius: float = 0.05,
        human_max_force: float = 1.0,
        human_damping: float = 5.0,
        grip_stiffness: float = 15.0,
        grip_damping: float = 3.0,
        hand_compliance: float = 0.02,
        robot_max_delta: float = 0.1,
        **common: Any,
    ) -> None:
        self._store_parameters(hand_compliance=hand_compliance)
        super().__init__(
            distance_weight=distance_weight, hand_distance_weight=hand_distance_weight, goal_bonus=goal_bonus,
            goal_radius=goal_radius, human_max_force=human_max_force, human_damping=human_damping,
            grip_stiffness=grip_stiffness, grip_damping=grip_damping, robot_max_delta=robot_max_delta, **common,
        )

    def _arm_yield(self, pull: np.ndarray) -> np.ndarray:
        """Joint deltas that move the hand by ``hand_compliance * pull`` (damped least squares)."""
        s0, s01 = np.sin(self._q[0]), np.sin(self._q[0] + self._q[1])
        c0, c01 = np.cos(self._q[0]), np.cos(self._q[0] + self._q[1])
        jac = LINK_LENGTH * np.array(((-s0 - s01, -s01), (c0 + c01, c01)))
        target = self.hand_compliance * pull
        return jac.T @ np.linalg.solve(jac @ jac.T + 1e-3 * np.eye(2), target)

    def _grip(self, human_action: np.ndarray, robot_action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """v0's forces, and the hand yields to the grip's pull (the grip is felt by both sides)."""
        force = self.human_max_force * human_action - self.human_damping * self._human_vel
        delta = self.robot_max_delta * robot_action
        if self._contact:
            grip = self.grip_stiffness * (self._hand_pos - self._human_pos) + self.grip_damping * (self._hand_vel - self._human_vel)
            force = force + grip
            delta = delta + self._arm_yield(-grip)
        return force, delta


parallel_env, env = env_functions(AssistiveReacherV1Env)
