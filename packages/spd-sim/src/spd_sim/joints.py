"""The canonical 56-D joint vector: order, names, limits and the left/right mirror map, defined once.

Every package reads these names; nothing else in SPD spells out the order.

Order (index ranges, half-open):
    [ 0,  6)  left arm   `left_joint1` .. `left_joint6`        (I2RT YAM Pro, base to flange)
    [ 6, 28)  left hand  `left_thumb_CMC_FE` .. `left_pinky_DIP` (Sharpa Wave, 22 joints)
    [28, 34)  right arm  `right_joint1` .. `right_joint6`
    [34, 56)  right hand `right_thumb_CMC_FE` .. `right_pinky_DIP`

All angles are radians. The same order is the order of the simulated robot's 56 position actuators, so a
command vector can be written to `MjData.ctrl[:56]` as is.

Mirror map: `mirror_joints(q)` swaps the two sides and flips the sign of the joints whose axis reverses under
the reflection y -> -y of the world (the robot's left/right symmetry plane is the world x-z plane). The signs
are derived from the compiled model's joint axes (see `spd_sim._robot`) and checked by a test; they are stored
here as data so that packages without MuJoCo (spd-data's loader, spd-policy) can use them.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from spd_sim._errors import InvalidInputError

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")

ARM_JOINTS: tuple[str, ...] = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
"""Arm joint names without the side prefix, base to flange (Menagerie `i2rt_yam` names)."""

HAND_JOINTS: tuple[str, ...] = (
    "thumb_CMC_FE",
    "thumb_CMC_AA",
    "thumb_MCP_FE",
    "thumb_MCP_AA",
    "thumb_IP",
    "index_MCP_FE",
    "index_MCP_AA",
    "index_PIP",
    "index_DIP",
    "middle_MCP_FE",
    "middle_MCP_AA",
    "middle_PIP",
    "middle_DIP",
    "ring_MCP_FE",
    "ring_MCP_AA",
    "ring_PIP",
    "ring_DIP",
    "pinky_CMC",
    "pinky_MCP_FE",
    "pinky_MCP_AA",
    "pinky_PIP",
    "pinky_DIP",
)
"""Sharpa Wave joint names without the side prefix (Menagerie `sharpa_wave` names)."""

FINGERS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")

NUM_ARM_JOINTS = len(ARM_JOINTS)  # 6
NUM_HAND_JOINTS = len(HAND_JOINTS)  # 22
NUM_SIDE_JOINTS = NUM_ARM_JOINTS + NUM_HAND_JOINTS  # 28
NUM_JOINTS = 2 * NUM_SIDE_JOINTS  # 56

LEFT_ARM = slice(0, 6)
LEFT_HAND = slice(6, 28)
RIGHT_ARM = slice(28, 34)
RIGHT_HAND = slice(34, 56)
SLICES: dict[str, slice] = {
    "left_arm": LEFT_ARM,
    "left_hand": LEFT_HAND,
    "right_arm": RIGHT_ARM,
    "right_hand": RIGHT_HAND,
}


def arm_slice(side: Side) -> slice:
    """Indices of one arm in the 56-D vector."""
    return SLICES[f"{_check_side(side)}_arm"]


def hand_slice(side: Side) -> slice:
    """Indices of one hand in the 56-D vector."""
    return SLICES[f"{_check_side(side)}_hand"]


def _check_side(side: str) -> str:
    if side not in SIDES:
        raise InvalidInputError(f"unknown side {side!r}; choose one of {SIDES}")
    return side


JOINT_NAMES: tuple[str, ...] = tuple(
    f"{side}_{name}" for side in SIDES for name in (*ARM_JOINTS, *HAND_JOINTS)
)
"""The 56 joint names in canonical order; also the names of the simulated robot's joints and actuators."""

# Joint limits [rad], (56, 2) as (lower, upper). Arm limits are Menagerie's `i2rt_yam` ranges; hand limits
# are Menagerie's `sharpa_wave` ranges (identical for both hands). `tests/test_joints.py` checks this table
# against the compiled model, so a Menagerie update that changes a range fails loudly instead of drifting.
_ARM_LIMITS_RAD = (
    (-2.61799, 3.05433),
    (0.0, 3.66519),
    (0.0, 3.66519),
    (-1.5708, 1.5708),
    (-1.5708, 1.5708),
    (-2.0944, 2.0944),
)
_HAND_LIMITS_RAD = (
    (-0.1745, 1.9199),
    (-0.3491, 0.3491),
    (-0.5236, 1.3963),
    (-0.3491, 0.3491),
    (0.0, 1.7453),
    *(((-0.174533, 1.5708), (-0.3491, 0.3491), (0.0, 1.7453), (0.0, 1.3963)) * 3),
    (0.0, 0.2618),
    (-0.174533, 1.5708),
    (-0.3491, 0.3491),
    (0.0, 1.7453),
    (0.0, 1.3963),
)
JOINT_LIMITS_RAD: np.ndarray = np.array((*_ARM_LIMITS_RAD, *_HAND_LIMITS_RAD) * 2, dtype=np.float64)
JOINT_LIMITS_RAD.setflags(write=False)

# Mirror signs per side-local joint (28): +1 keeps the angle, -1 negates it, when a joint's motion is
# reflected through the world x-z plane onto the other side. Arms: yaw (joint1) and the wrist roll/yaw joints (5, 6) flip,
# pitch joints (2, 3, 4) keep. Hands: the right hand is Menagerie's exact mirror of the left (its joint axes are the
# reflected ones), so the same angle gives the mirrored pose and every sign is +1.
_ARM_MIRROR_SIGN = (-1.0, 1.0, 1.0, 1.0, -1.0, -1.0)
_HAND_MIRROR_SIGN = (1.0,) * NUM_HAND_JOINTS
MIRROR_SIGN: np.ndarray = np.array((*_ARM_MIRROR_SIGN, *_HAND_MIRROR_SIGN) * 2, dtype=np.float64)
MIRROR_SIGN.setflags(write=False)
MIRROR_PERM: np.ndarray = np.concatenate(
    [np.arange(NUM_SIDE_JOINTS, NUM_JOINTS), np.arange(0, NUM_SIDE_JOINTS)]
)
"""`mirrored[i] = MIRROR_SIGN[i] * q[MIRROR_PERM[i]]`: joint i of the mirrored vector comes from the other side."""
MIRROR_PERM.setflags(write=False)


def mirror_joints(q: np.ndarray) -> np.ndarray:
    """Reflect joint vectors of shape (..., 56) through the robot's left/right symmetry plane.

    Works for positions, velocities, commands and their deltas alike (the map is linear). Applying it twice
    is the identity.
    """
    q = np.asarray(q)
    if q.shape[-1] != NUM_JOINTS:
        raise InvalidInputError(f"expected a (..., {NUM_JOINTS}) joint array, got shape {q.shape}")
    return q[..., MIRROR_PERM] * MIRROR_SIGN.astype(q.dtype, copy=False)


def clip_to_limits(q_rad: np.ndarray) -> np.ndarray:
    """Clamp a (..., 56) joint vector into `JOINT_LIMITS_RAD`."""
    return np.clip(q_rad, JOINT_LIMITS_RAD[:, 0], JOINT_LIMITS_RAD[:, 1])


__all__ = [
    "ARM_JOINTS",
    "FINGERS",
    "HAND_JOINTS",
    "JOINT_LIMITS_RAD",
    "JOINT_NAMES",
    "LEFT_ARM",
    "LEFT_HAND",
    "MIRROR_PERM",
    "MIRROR_SIGN",
    "NUM_ARM_JOINTS",
    "NUM_HAND_JOINTS",
    "NUM_JOINTS",
    "NUM_SIDE_JOINTS",
    "RIGHT_ARM",
    "RIGHT_HAND",
    "SIDES",
    "SLICES",
    "Side",
    "arm_slice",
    "clip_to_limits",
    "hand_slice",
    "mirror_joints",
]
