"""Hand keypoint conventions (WebXR `XRHand`, Manus glove) and the palm-centric frame shared by all of them.

Both conventions give 25 points per hand in the same anatomical order: the wrist, then four thumb joints
(metacarpal base .. tip), then five per finger (metacarpal base, knuckle, two inner joints, tip) for index,
middle, ring, pinky. They differ in names, coordinate frame, handedness of that frame and unit:

    * `"webxr"`: `XRHand` joint poses from `XRFrame.getJointPose(joint, referenceSpace)`; right-handed,
      y up, -z forward, metres. Only the positions are used here (orientations are ignored).
    * `"manus"`: Manus Core raw skeleton nodes, as spd-hw's glove node requests them from the SDK:
      right-handed, z up, x away from the viewer, metres (`CoordinateSystemVUH(XFromViewer, PositiveZ,
      Right, 1.0)`).
    * `"manus_unreal"`: the Manus SDK's Unreal default: left-handed, z up, centimetres. Left-handed input is
      mirrored (z -> -z) and scaled to metres before anything else, which is what makes the handedness of
      the frame matter and is what `tests/test_keypoints.py` checks.

Palm frame (`palm_frame`), identical for both hands and equal in meaning to the robot's wrist site
(`spd_sim.WRIST_SITES`): origin at the wrist keypoint; +z from the wrist to the middle-finger knuckle
(distal); +x out of the palm (volar), perpendicular to z; +y = z x x (towards the thumb on a right hand,
towards the little finger on a left hand, exactly as on the two mirrored Sharpa Wave hands).
The volar normal is `s * (index_knuckle - wrist) x (pinky_knuckle - wrist)` with s = +1 for a right hand
and -1 for a left hand (in right-handed coordinates): handedness is an explicit argument, never guessed.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_retarget._errors import InvalidInputError, check_choice
from spd_sim import joints

_FINGER_PARTS = ("metacarpal", "phalanx-proximal", "phalanx-intermediate", "phalanx-distal", "tip")
XRHAND_JOINTS: tuple[str, ...] = (
    "wrist",
    "thumb-metacarpal",
    "thumb-phalanx-proximal",
    "thumb-phalanx-distal",
    "thumb-tip",
    *(f"{finger}-finger-{part}" for finger in ("index", "middle", "ring") for part in _FINGER_PARTS),
    *(f"pinky-finger-{part}" for part in _FINGER_PARTS),
)
"""The 25 WebXR XRHand joint names in `XRHand` iteration order."""

_MANUS_PARTS = ("metacarpal", "proximal", "intermediate", "distal", "tip")
MANUS_KEYPOINTS: tuple[str, ...] = (
    "hand",
    "thumb_metacarpal",
    "thumb_proximal",
    "thumb_distal",
    "thumb_tip",
    *(f"{finger}_{part}" for finger in ("index", "middle", "ring", "pinky") for part in _MANUS_PARTS),
)
"""The 25 Manus raw-skeleton node names (chain order hand, thumb, index, middle, ring, pinky; base to tip)."""

NUM_KEYPOINTS = 25
WRIST = 0
FINGERTIP_KEYPOINTS: tuple[int, ...] = (4, 9, 14, 19, 24)
"""Fingertip indices, thumb..pinky (`spd_sim.joints.FINGERS` order)."""
KNUCKLES: dict[str, int] = {"index": 6, "middle": 11, "ring": 16, "pinky": 21}
"""Knuckle (MCP: proximal phalanx base) indices of the four fingers."""


@dataclasses.dataclass(frozen=True)
class KeypointConvention:
    name: str
    joint_names: tuple[str, ...]
    right_handed: bool
    """Handedness of the input coordinate frame; left-handed input is mirrored (z -> -z) on the way in."""
    unit_m: float
    """Metres per input unit."""
    up_axis: str
    """Documentation only: the palm frame does not depend on the input frame's orientation."""


KEYPOINT_CONVENTIONS: dict[str, KeypointConvention] = {
    "webxr": KeypointConvention("webxr", XRHAND_JOINTS, right_handed=True, unit_m=1.0, up_axis="+y"),
    "manus": KeypointConvention("manus", MANUS_KEYPOINTS, right_handed=True, unit_m=1.0, up_axis="+z"),
    "manus_unreal": KeypointConvention(
        "manus_unreal", MANUS_KEYPOINTS, right_handed=False, unit_m=0.01, up_axis="+z"
    ),
}


def convention(name: str) -> KeypointConvention:
    conv = KEYPOINT_CONVENTIONS.get(name)
    return (
        conv
        if conv is not None
        else KEYPOINT_CONVENTIONS[check_choice("keypoint convention", name, KEYPOINT_CONVENTIONS)]
    )


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of two (3,) vectors (np.cross costs ~15 us per call for its generality)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def check_keypoints(keypoints: np.ndarray, name: str = "keypoints") -> np.ndarray:
    """(25, 3) float64 copy; raises InvalidInputError on a wrong shape. NaNs pass (see `keypoints_valid`)."""
    k = np.asarray(keypoints, dtype=np.float64)
    if k.shape != (NUM_KEYPOINTS, 3):
        raise InvalidInputError(f"{name} must have shape ({NUM_KEYPOINTS}, 3), got {k.shape}")
    return k


def keypoints_valid(keypoints: np.ndarray | None) -> bool:
    """True when all 25 points are present and finite and the palm is not degenerate."""
    if keypoints is None:
        return False
    k = np.asarray(keypoints)
    if k.shape != (NUM_KEYPOINTS, 3) or not np.isfinite(np.sum(k)):  # a sum is NaN/inf iff an entry is
        return False
    a, b = k[KNUCKLES["index"]] - k[WRIST], k[KNUCKLES["pinky"]] - k[WRIST]
    n = _cross3(a, b)
    scale = float(np.dot(a, a) * np.dot(b, b))
    return float(np.dot(n, n)) > 1e-12 * scale and scale > 0.0


def to_right_handed_m(keypoints: np.ndarray, conv: KeypointConvention) -> np.ndarray:
    """Input-convention points (25, 3) -> right-handed coordinates in metres (same axes otherwise)."""
    k = check_keypoints(keypoints)
    if conv.unit_m != 1.0:
        k = k * conv.unit_m
    if not conv.right_handed:
        k = k * np.array([1.0, 1.0, -1.0])
    return k


def palm_frame(keypoints_m: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """Palm frame of right-handed, metric keypoints (25, 3): (`p_in_palm` (3,), `R_in_palm` (3, 3)).

    Columns of `R_in_palm` are the palm x (volar), y, z (distal) axes in input coordinates.
    """
    check_choice("side", side, joints.SIDES)
    k = keypoints_m
    origin = k[WRIST]
    z = k[KNUCKLES["middle"]] - origin
    z /= np.linalg.norm(z)
    s = 1.0 if side == "right" else -1.0
    n = s * _cross3(k[KNUCKLES["index"]] - origin, k[KNUCKLES["pinky"]] - origin)
    x = n - np.dot(n, z) * z
    x /= np.linalg.norm(x)
    y = _cross3(z, x)
    return origin.copy(), np.stack([x, y, z], axis=1)


def keypoints_in_palm(keypoints: np.ndarray, side: str, convention_name: str = "webxr") -> np.ndarray:
    """25 keypoints in `convention_name` -> (25, 3) [m] in the palm frame of the `side` hand."""
    k = to_right_handed_m(keypoints, convention(convention_name))
    origin, R = palm_frame(k, side)
    return (k - origin) @ R


def fingertips_in_palm(keypoints: np.ndarray, side: str, convention_name: str = "webxr") -> np.ndarray:
    """The five fingertips (5, 3) [m] in the palm frame, thumb..pinky."""
    k = to_right_handed_m(keypoints, convention(convention_name))
    origin, R = palm_frame(k, side)
    return (k[_FINGERTIP_KEYPOINTS] - origin) @ R


_FINGERTIP_KEYPOINTS = np.array(FINGERTIP_KEYPOINTS)
