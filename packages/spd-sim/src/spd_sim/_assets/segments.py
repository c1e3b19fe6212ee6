"""Capsules and boxes laid between two points: the building block of rings (mug handles, cup lips, hooks).

Poses are in the parent body's frame; quaternions are MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

import mujoco
import numpy as np


def z_to_direction_quat(direction: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) rotating the +z axis onto `direction`."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    quat = np.zeros(4)
    mujoco.mju_quatZ2Vec(quat, d)
    return quat


def add_capsule_between(
    body: mujoco.MjsBody, name: str, p0_m: np.ndarray, p1_m: np.ndarray, radius_m: float, **geom_kwargs
) -> mujoco.MjsGeom:
    """A capsule whose axis runs from `p0_m` to `p1_m` (body frame), with `size[1]` its true half-length."""
    p0, p1 = np.asarray(p0_m, dtype=np.float64), np.asarray(p1_m, dtype=np.float64)
    half = float(np.linalg.norm(p1 - p0) / 2)
    return body.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[radius_m, half, 0.0],
        pos=list((p0 + p1) / 2),
        quat=list(z_to_direction_quat(p1 - p0)),
        **geom_kwargs,
    )


def yaw_pitch_quat(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """Rotation about z by `yaw_rad`, then about the new y axis by `pitch_rad` (w, x, y, z)."""
    qz = np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])
    qy = np.array([np.cos(pitch_rad / 2), 0.0, np.sin(pitch_rad / 2), 0.0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qy)
    return out
