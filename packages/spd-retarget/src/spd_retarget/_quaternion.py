"""Quaternion conventions and the few rotation operations retargeting needs.

Two orders meet here and are never mixed silently:
    * WebXR (`XRRigidTransform.orientation`, DOMPointReadOnly) and most headset SDKs: x-y-z-w (`xyzw`).
    * MuJoCo and mink: w-x-y-z (`wxyz`).
Every function in spd_retarget takes and returns w-x-y-z unless its argument name says `xyzw`; convert at the
boundary with `xyzw_to_wxyz` / `wxyz_to_xyzw`. Quaternions are unit, Hamilton product, active rotations;
`R` are (3, 3) rotation matrices with `v_parent = R_parent_child @ v_child`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_retarget._errors import InvalidInputError


def xyzw_to_wxyz(quat_xyzw: np.ndarray) -> np.ndarray:
    """(..., 4) x-y-z-w (WebXR) -> (..., 4) w-x-y-z (MuJoCo)."""
    q = np.asarray(quat_xyzw, dtype=np.float64)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) w-x-y-z (MuJoCo) -> (..., 4) x-y-z-w (WebXR)."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def normalized_wxyz(quat_wxyz: np.ndarray, name: str = "quat_wxyz") -> np.ndarray:
    """Check shape (4,) and finiteness, return the unit quaternion with w >= 0."""
    q = np.asarray(quat_wxyz, dtype=np.float64)
    if q.shape != (4,):
        raise InvalidInputError(f"{name} must have shape (4,), got {q.shape}")
    n = float(np.sqrt(np.dot(q, q)))
    if not np.isfinite(n) or n < 1e-9:
        raise InvalidInputError(f"{name} must be a finite non-zero quaternion, got {q.tolist()}")
    q = q / n
    return -q if q[0] < 0 else q


def mat_from_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """(4,) w-x-y-z -> (3, 3) rotation matrix."""
    mat = np.empty(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, dtype=np.float64))
    return mat.reshape(3, 3)


def wxyz_from_mat(R: np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix -> (4,) w-x-y-z with w >= 0."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=np.float64).reshape(9))
    return -q if q[0] < 0 else q


def quat_mul(a_wxyz: np.ndarray, b_wxyz: np.ndarray) -> np.ndarray:
    """Hamilton product a * b (apply b first, then a)."""
    out = np.empty(4)
    mujoco.mju_mulQuat(out, np.asarray(a_wxyz, dtype=np.float64), np.asarray(b_wxyz, dtype=np.float64))
    return out


def quat_conj(quat_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(quat_wxyz, dtype=np.float64)
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_angle_rad(a_wxyz: np.ndarray, b_wxyz: np.ndarray) -> float:
    """Angle of the rotation between two orientations, in [0, pi] rad."""
    d = quat_mul(quat_conj(a_wxyz), b_wxyz)  # atan2 form: accurate near 0, unlike arccos(dot)
    return 2.0 * float(np.arctan2(np.linalg.norm(d[1:]), abs(d[0])))


def slerp_wxyz(a_wxyz: np.ndarray, b_wxyz: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation from a (t = 0) to b (t = 1), shortest path."""
    a = np.asarray(a_wxyz, dtype=np.float64)
    b = np.asarray(b_wxyz, dtype=np.float64)
    d = float(np.dot(a, b))
    if d < 0.0:
        b, d = -b, -d
    if d > 0.9995:  # nearly parallel: normalised lerp is exact to 1e-7 here
        q = a + t * (b - a)
        return q / np.linalg.norm(q)
    theta = np.arccos(d)
    s = np.sin(theta)
    return (np.sin((1.0 - t) * theta) * a + np.sin(t * theta) * b) / s


def random_wxyz(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random unit quaternion (w >= 0)."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q
