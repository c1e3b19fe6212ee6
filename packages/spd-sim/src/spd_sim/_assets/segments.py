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


def add_box_ring(
    body: mujoco.MjsBody,
    prefix: str,
    n: int,
    radius_m: float,
    z_m: float,
    size_m: list[float],
    pitch_rad: float,
    **geom_kw,
) -> list[mujoco.MjsGeom]:
    """`n` boxes around the body's z axis (a polygonal cup wall, a plate rim): box k, named `<prefix>_<k:02d>`,
    has half-sizes `size_m` (3,) [m], its centre on the circle of `radius_m` at height `z_m` (body frame) at
    yaw 2 pi k / n, and is pitched by `pitch_rad` about its own y axis (`yaw_pitch_quat`)."""
    geoms = []
    for k in range(n):
        phi = 2 * np.pi * k / n
        geoms.append(
            body.add_geom(
                name=f"{prefix}_{k:02d}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=list(size_m),
                pos=[radius_m * np.cos(phi), radius_m * np.sin(phi), z_m],
                quat=list(yaw_pitch_quat(phi, pitch_rad)),
                **geom_kw,
            )
        )
    return geoms
