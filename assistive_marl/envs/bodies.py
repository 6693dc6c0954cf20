"""Bodies shared by the arm-care envs: a human right arm of primitives and a KUKA iiwa with a tool.

The human is torso and head as static shapes plus a right arm: a 3-DoF shoulder (abduction about x,
flexion about y, humeral rotation about the upper arm's axis), a 1-DoF elbow, and a hand, built from
capsules and a sphere of adult size (upper arm 0.27 m, radius 0.04 m; forearm 0.25 m, radius 0.03 m;
Assistive Gym's male human is 0.279 / 0.257 m, 0.043 / 0.033 m). With every joint at zero the arm
hangs straight down (-z); its links run along -z of their frames.

The robot is the 7-DoF KUKA LBR iiwa shipped in ``pybullet_data``; a tool (scratcher or washcloth,
a capsule) is appended to its flange as a fixed link so the tool is part of the same multibody: no
constraint to drift, one ``getLinkState`` for its pose. The URDF is written once per process to a
temporary directory (atomically, so a half-written file is never loaded).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass

import numpy as np
import pybullet as p
import pybullet_data

from assistive_marl.files import write_atomic

__all__ = ["HumanArm", "build_human_arm", "ToolArm", "load_tool_arm", "UPPER_ARM", "FOREARM", "WRIST_GAP"]

UPPER_ARM = dict(length=0.27, radius=0.04, mass=2.0)
FOREARM = dict(length=0.25, radius=0.03, mass=1.5)
HAND_RADIUS = 0.04
WRIST_GAP = 0.01  #: the hand's frame (the wrist) lies this far past the forearm's end
#: Link indices of the arm multibody.
UPPER_LINK, FORE_LINK, HAND_LINK = 2, 3, 4
ARM_JOINTS = [0, 1, 2, 3]
#: Joint limits (rad): shoulder about x (+ = towards the body), shoulder about y (- = forward),
#: humeral rotation, elbow (- = flexed).
ARM_LIMITS = np.array([[-1.2, 0.4], [-2.4, 0.6], [-1.2, 1.2], [-2.4, 0.0]])
SKIN = (0.92, 0.72, 0.6, 1.0)


@dataclass
class HumanArm:
    body: int
    joints: list[int]
    limits: np.ndarray
    #: Link index and (length, radius) of each limb that can carry a target point.
    limbs: dict[str, tuple[int, float, float]]


def build_human_arm(client: int, shoulder: np.ndarray, base_orientation=(0.0, 0.0, 0.0, 1.0)) -> HumanArm:
    """The right arm as a multibody whose fixed base is the shoulder joint."""
    cid = client
    shapes, visuals = [], []
    for limb in (UPPER_ARM, FOREARM):
        length, radius = limb["length"], limb["radius"]
        centre = [0, 0, -length / 2]
        shapes.append(
            p.createCollisionShape(
                p.GEOM_CAPSULE, radius=radius, height=length, collisionFramePosition=centre, physicsClientId=cid
            )
        )
        visuals.append(
            p.createVisualShape(
                p.GEOM_CAPSULE, radius=radius, length=length, visualFramePosition=centre, rgbaColor=SKIN,
                physicsClientId=cid,
            )
        )
    hand = p.createCollisionShape(p.GEOM_SPHERE, radius=HAND_RADIUS, physicsClientId=cid)
    hand_vis = p.createVisualShape(p.GEOM_SPHERE, radius=HAND_RADIUS, rgbaColor=SKIN, physicsClientId=cid)
    up, fore = UPPER_ARM, FOREARM
    body = p.createMultiBody(
        baseMass=0,
        basePosition=list(shoulder),
        baseOrientation=list(base_orientation),
        linkMasses=[0.1, 0.1, up["mass"], fore["mass"], 0.4],
        linkCollisionShapeIndices=[-1, -1, shapes[0], shapes[1], hand],
        linkVisualShapeIndices=[-1, -1, visuals[0], visuals[1], hand_vis],
        linkPositions=[[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, -up["length"]], [0, 0, -fore["length"] - WRIST_GAP]],
        linkOrientations=[[0, 0, 0, 1]] * 5,
        linkInertialFramePositions=[[0, 0, 0], [0, 0, 0], [0, 0, -up["length"] / 2], [0, 0, -fore["length"] / 2], [0, 0, 0]],
        linkInertialFrameOrientations=[[0, 0, 0, 1]] * 5,
        linkParentIndices=[0, 1, 2, 3, 4],
        linkJointTypes=[p.JOINT_REVOLUTE] * 4 + [p.JOINT_FIXED],
        linkJointAxis=[[1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 1, 0], [0, 0, 1]],
        physicsClientId=cid,
    )
    for j, (lo, hi) in zip(ARM_JOINTS, ARM_LIMITS):
        p.changeDynamics(body, j, jointLowerLimit=lo, jointUpperLimit=hi, jointDamping=0.5, physicsClientId=cid)
    limbs = {
        "upper": (UPPER_LINK, up["length"], up["radius"]),
        "fore": (FORE_LINK, fore["length"], fore["radius"]),
    }
    return HumanArm(body=body, joints=list(ARM_JOINTS), limits=ARM_LIMITS.copy(), limbs=limbs)


def surface_point(length: float, radius: float, along: float, around: float) -> np.ndarray:
    """A point on a limb's skin in the limb's frame: ``along`` in [0, 1] from the proximal joint,
    ``around`` the angle (rad) about the limb's axis from its local +x."""
    return np.array((radius * np.cos(around), radius * np.sin(around), -along * length))


# ---------------------------------------------------------------------------------------------- robot
KUKA_JOINTS = [0, 1, 2, 3, 4, 5, 6]
TOOL_LINK = 7


@dataclass
class ToolArm:
    body: int
    joints: list[int]
    limits: np.ndarray
    tool_link: int


def _tool_arm_urdf(tool_length: float, tool_radius: float, tool_rgba: tuple[float, ...]) -> str:
    """Path of the iiwa URDF with a capsule tool on its flange; written once, atomically."""
    data = pybullet_data.getDataPath()
    with open(os.path.join(data, "kuka_iiwa", "model.urdf"), encoding="utf-8") as handle:
        text = handle.read()
    mesh_dir = os.path.join(data, "kuka_iiwa", "meshes") + "/"
    text = text.replace('filename="meshes/', f'filename="{mesh_dir}')
    # The tool link's frame sits at the tip's centre; the capsule runs back to the flange.
    flange = 0.045
    half = tool_length / 2
    cylinder = max(tool_length - 2 * tool_radius, 1e-3)
    rgba = " ".join(f"{c:g}" for c in tool_rgba)
    tool = f"""
  <joint name="tool_joint" type="fixed">
    <parent link="lbr_iiwa_link_7"/>
    <child link="tool"/>
    <origin rpy="0 0 0" xyz="0 0 {flange + tool_length - tool_radius:.4f}"/>
  </joint>
  <link name="tool">
    <inertial><origin xyz="0 0 {-half:.4f}"/><mass value="0.1"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-5"/></inertial>
    <visual><origin xyz="0 0 {-(half - tool_radius):.4f}"/>
      <geometry><capsule radius="{tool_radius}" length="{cylinder:.4f}"/></geometry>
      <material name="tool"><color rgba="{rgba}"/></material></visual>
    <collision><origin xyz="0 0 {-(half - tool_radius):.4f}"/>
      <geometry><capsule radius="{tool_radius}" length="{cylinder:.4f}"/></geometry></collision>
  </link>
</robot>"""
    text = text[: text.rindex("</robot>")] + tool
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    directory = os.path.join(tempfile.gettempdir(), "assistive_marl_urdf")
    os.makedirs(directory, exist_ok=True)
    path = os.path.join(directory, f"iiwa_tool_{digest}.urdf")
    if not os.path.exists(path):
        write_atomic(path, text)
    return path


def load_tool_arm(
    client: int,
    base_position: np.ndarray,
    base_yaw: float,
    *,
    tool_length: float = 0.12,
    tool_radius: float = 0.012,
    tool_rgba: tuple[float, ...] = (0.9, 0.9, 0.9, 1.0),
) -> ToolArm:
    path = _tool_arm_urdf(tool_length, tool_radius, tool_rgba)
    body = p.loadURDF(
        path,
        basePosition=list(base_position),
        baseOrientation=p.getQuaternionFromEuler((0, 0, base_yaw)),
        useFixedBase=True,
        flags=p.URDF_ENABLE_CACHED_GRAPHICS_SHAPES,
        physicsClientId=client,
    )
    limits = np.array(
        [p.getJointInfo(body, j, physicsClientId=client)[8:10] for j in KUKA_JOINTS], dtype=np.float64
    )
    return ToolArm(body=body, joints=list(KUKA_JOINTS), limits=limits, tool_link=TOOL_LINK)
