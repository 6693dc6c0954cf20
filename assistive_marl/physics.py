"""Small PyBullet helpers shared by the envs: primitive bodies, batched joint access, quaternions, and
handing closed clients' memory back to the OS."""

from __future__ import annotations

import ctypes
import math
from typing import Sequence

import numpy as np
import pybullet as p

__all__ = [
    "norm",
    "clip",
    "configure_world",
    "visual_body",
    "static_body",
    "joint_positions",
    "disable_collisions",
    "rotate",
    "release_freed_memory",
]


def norm(vector: np.ndarray) -> float:
    """Euclidean norm of a small vector (np.linalg.norm's generality costs ~3 us a call)."""
    return math.sqrt(float(np.dot(vector, vector)))


def clip(values: np.ndarray, low: np.ndarray | float, high: np.ndarray | float) -> np.ndarray:
    """np.clip without its dispatch overhead (~2 us a call on the step's hot path)."""
    return np.minimum(np.maximum(values, low), high)


def configure_world(client: int, *, gravity: float, env_dt: float, substeps: int, solver_iterations: int = 10) -> None:
    """One ``stepSimulation`` call advances ``env_dt`` seconds in ``substeps`` internal steps.

    Bullet's default of 50 solver iterations costs twice the time of 10 on these scenes with no
    visible change in joint tracking or contact (checked by the physics tests).
    """
    p.resetSimulation(physicsClientId=client)
    p.setGravity(0.0, 0.0, -gravity, physicsClientId=client)
    p.setPhysicsEngineParameter(
        fixedTimeStep=env_dt, numSubSteps=substeps, numSolverIterations=solver_iterations,
        deterministicOverlappingPairs=1, physicsClientId=client
    )


def visual_body(
    client: int, shape: int, rgba: Sequence[float], position: Sequence[float], **shape_kwargs: float
) -> int:
    """A body that is seen but never collides (goal markers)."""
    vis = p.createVisualShape(shape, rgbaColor=list(rgba), physicsClientId=client, **shape_kwargs)
    return p.createMultiBody(baseMass=0, baseVisualShapeIndex=vis, basePosition=list(position), physicsClientId=client)


def static_body(
    client: int,
    shape: int,
    rgba: Sequence[float],
    position: Sequence[float],
    orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    **shape_kwargs: float,
) -> int:
    """A fixed body with a primitive collision shape (torso, head, furniture)."""
    col_kwargs = dict(shape_kwargs)
    if shape in (p.GEOM_CAPSULE, p.GEOM_CYLINDER) and "length" in col_kwargs:
        col_kwargs["height"] = col_kwargs.pop("length")
    col = p.createCollisionShape(shape, physicsClientId=client, **col_kwargs)
    vis = p.createVisualShape(shape, rgbaColor=list(rgba), physicsClientId=client, **shape_kwargs)
    return p.createMultiBody(
        baseMass=0,
        baseCollisionShapeIndex=col,
        baseVisualShapeIndex=vis,
        basePosition=list(position),
        baseOrientation=list(orientation),
        physicsClientId=client,
    )


def joint_positions(client: int, body: int, joints: Sequence[int]) -> np.ndarray:
    states = p.getJointStates(body, joints, physicsClientId=client)
    return np.fromiter((s[0] for s in states), dtype=np.float64, count=len(joints))


def disable_collisions(client: int, body: int, links: Sequence[int]) -> None:
    """Take links (-1 = base) out of collision detection entirely."""
    for link in links:
        p.setCollisionFilterGroupMask(body, link, 0, 0, physicsClientId=client)


def rotate(quaternion: Sequence[float], vector: Sequence[float]) -> np.ndarray:
    """Rotate ``vector`` by the unit quaternion (x, y, z, w); plain floats, as np.cross costs ~10 us."""
    x, y, z, w = quaternion
    vx, vy, vz = vector
    # t = 2 * (q_xyz x v); v' = v + w t + q_xyz x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return np.array(
        (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))
    )


def _malloc_trim() -> "ctypes._CFuncPtr | None":
    try:
        return ctypes.CDLL(None).malloc_trim  # glibc
    except (AttributeError, OSError):  # macOS, Windows, musl
        return None


_MALLOC_TRIM = _malloc_trim()


def release_freed_memory() -> None:
    """Hand the heap that closed PyBullet clients freed back to the OS.

    A client takes about 30 MB of heap (a bare DIRECT client 29 MB, an itch or bathing scene 37 MB)
    and glibc keeps a freed heap mapped, so a process that once held an evaluation chunk of 200
    scenes kept about 7 GB for the rest of its life (each of ``reproduce``'s workers, and the main
    process after a build report). glibc's ``malloc_trim``; a no-op where there is none.
    """
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)
