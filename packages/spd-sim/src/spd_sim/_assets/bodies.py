"""An object's body in the world: where it stands (a yaw about world z), free or static, and its friction.

Every object family adds its bodies through these, so that a free object is always a body with one free
joint named `<name>_free`, and every contact uses the same torsional and rolling friction.
"""

from __future__ import annotations

import mujoco
import numpy as np

TORSIONAL_FRICTION = 0.005
"""MuJoCo's second friction coefficient of every object geom (torsional, with condim >= 4)."""
ROLLING_FRICTION = 0.0001
"""MuJoCo's third friction coefficient of every object geom (rolling, with condim 6)."""


def friction(sliding: float) -> list[float]:
    """The (3,) MuJoCo `friction` of an object geom with sliding coefficient `sliding`."""
    return [sliding, TORSIONAL_FRICTION, ROLLING_FRICTION]


def yaw_quat_wxyz(yaw_rad: float) -> list[float]:
    """(4,) w-x-y-z quaternion of a rotation by `yaw_rad` about +z."""
    return [np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)]


def add_static_body(spec: mujoco.MjSpec, name: str, pos_m: np.ndarray, yaw_rad: float) -> mujoco.MjsBody:
    """A world-fixed body (rack, bin, tree) at `pos_m` (world), turned `yaw_rad` about z."""
    return spec.worldbody.add_body(name=name, pos=list(pos_m), quat=yaw_quat_wxyz(yaw_rad))


def add_free_body(
    spec: mujoco.MjSpec, name: str, pos_m: np.ndarray, quat_wxyz: np.ndarray | list[float]
) -> mujoco.MjsBody:
    """A free body (one free joint, `<name>_free`) with its frame at `pos_m` / `quat_wxyz` (world)."""
    body = spec.worldbody.add_body(name=name, pos=list(pos_m), quat=list(quat_wxyz))
    body.add_freejoint(name=f"{name}_free")
    return body
