"""A synthetic operator: a simple human hand model that produces XRHand keypoints and wrist poses.

Used by the tests, the benchmark and the debug view in place of a headset. The hand is built in its palm
frame (see `spd_retarget._keypoints`: x volar, z distal, y = z x x) from bone lengths of an adult hand
(about 19 cm wrist to middle tip); fingers are planar chains flexing towards +x, abducting about x; the
thumb's joints lie on a smooth curve from its base to its tip. A left hand is the right hand with palm-frame
y negated (mirror image), which is also how the two Sharpa Wave hands relate.

`SyntheticOperator.sample(t_s)` gives both hands in WebXR coordinates (y up, -z forward, metres) with
x-y-z-w wrist quaternions, cycling through the calibration poses while the wrists trace slow circles.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_retarget._errors import check_choice
from spd_retarget._keypoints import FINGERTIP_KEYPOINTS, NUM_KEYPOINTS
from spd_retarget._quaternion import wxyz_from_mat, wxyz_to_xyzw
from spd_sim import joints

CALIBRATION_POSES: tuple[str, ...] = (
    "flat",
    "fist",
    "pinch_index",
    "pinch_middle",
    "pinch_ring",
    "pinch_pinky",
    "spread",
)
"""Poses an operator holds during calibration (and the synthetic hand can make)."""

# Right hand, palm frame [m]: metacarpal bases and knuckles (x = 0 is the palm plane), phalanx lengths.
_BASES = np.array([[0.0, 0.020, 0.012], [0.0, 0.006, 0.012], [0.0, -0.008, 0.012], [0.0, -0.020, 0.012]])
_KNUCKLES = np.array([[0.0, 0.024, 0.088], [0.0, 0.0, 0.092], [0.0, -0.021, 0.087], [0.0, -0.040, 0.077]])
_PHALANGES = np.array(
    [[0.044, 0.026, 0.022], [0.049, 0.030, 0.024], [0.046, 0.028, 0.023], [0.035, 0.020, 0.020]]
)
_THUMB_BASE = np.array([0.012, 0.022, 0.022])

# Finger angles [rad] per pose: (mcp_flex, abduction towards the thumb, pip, dip) for index..pinky.
_RELAXED = (0.15, 0.0, 0.15, 0.1)
_FINGER_POSES: dict[str, tuple[tuple[float, float, float, float], ...]] = {
    "flat": ((0.0, 0.0, 0.0, 0.0),) * 4,
    "fist": ((1.45, 0.0, 1.65, 1.0),) * 4,
    "spread": ((0.0, 0.30, 0.0, 0.0), (0.0, 0.05, 0.0, 0.0), (0.0, -0.2, 0.0, 0.0), (0.0, -0.4, 0.0, 0.0)),
}
_PINCH_FINGER = (0.75, 0.0, 0.75, 0.45)
# Thumb tip per pose (right hand, palm frame) where not a pinch.
_THUMB_TIPS: dict[str, tuple[float, float, float]] = {
    "flat": (0.025, 0.085, 0.085),
    "fist": (0.055, 0.000, 0.075),
    "spread": (0.005, 0.105, 0.060),
}


def _finger_points(knuckle: np.ndarray, base: np.ndarray, lengths: np.ndarray, angles) -> np.ndarray:
    """(5, 3): metacarpal base, knuckle, PIP, DIP, tip of one finger."""
    mcp, abd, pip, dip = angles
    points = [base, knuckle]
    flex = 0.0
    p = knuckle.copy()
    for length, joint in zip(lengths, (mcp, pip, dip), strict=True):
        flex += joint
        direction = np.array([np.sin(flex) * np.cos(abd), np.sin(abd), np.cos(flex) * np.cos(abd)])
        p = p + length * direction
        points.append(p)
    return np.array(points)


def _thumb_points(tip: np.ndarray) -> np.ndarray:
    """(4, 3): thumb metacarpal base, MCP, IP, tip on a quadratic curve bulging radially from base to tip."""
    control = _THUMB_BASE + np.array([0.0, 0.045, 0.03])
    t = np.array([0.0, 0.45, 0.75, 1.0])[:, None]
    return (1 - t) ** 2 * _THUMB_BASE + 2 * (1 - t) * t * control + t**2 * tip


def pose_keypoints_palm(pose: str, side: str = "right", scale: float = 1.0) -> np.ndarray:
    """Keypoints (25, 3) [m] of a named pose in the `side` hand's palm frame, XRHand order."""
    check_choice("calibration pose", pose, CALIBRATION_POSES)
    check_choice("side", side, joints.SIDES)
    if pose.startswith("pinch_"):
        target = ("index", "middle", "ring", "pinky").index(pose.removeprefix("pinch_"))
        fingers = tuple(_PINCH_FINGER if i == target else _RELAXED for i in range(4))
    else:
        fingers = _FINGER_POSES[pose]
    chains = [_finger_points(_KNUCKLES[i], _BASES[i], _PHALANGES[i], fingers[i]) for i in range(4)]
    if pose.startswith("pinch_"):
        thumb_tip = chains[target][-1] + np.array([0.004, 0.006, 0.0])  # pads touching, tips side by side
    else:
        thumb_tip = np.array(_THUMB_TIPS[pose])
    k = np.concatenate([[np.zeros(3)], _thumb_points(thumb_tip), *chains]) * scale
    assert k.shape == (NUM_KEYPOINTS, 3)
    if side == "left":
        k[:, 1] = -k[:, 1]
    return k


R_WEBXR_PALM_DOWN = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Right-hand palm frame in WebXR coordinates for a palm facing down (volar = -y), fingers forward (-z)."""


def palm_to_world(
    keypoints_palm: np.ndarray, p_world_palm: np.ndarray, R_world_palm: np.ndarray
) -> np.ndarray:
    """(25, 3) palm-frame points -> world (e.g. WebXR) points."""
    return keypoints_palm @ R_world_palm.T + p_world_palm


@dataclasses.dataclass(frozen=True)
class SyntheticOperatorConfig:
    pose_period_s: float = 2.0
    """Time from one calibration pose to the next (half of it held, half blending)."""
    circle_radius_m: float = 0.05
    circle_period_s: float = 6.0
    rock_amplitude_rad: float = 0.3
    """Wrist roll oscillation amplitude."""
    scale: float = 1.0
    center_m: dict[str, tuple[float, float, float]] = dataclasses.field(
        default_factory=lambda: {"left": (-0.2, 1.1, -0.35), "right": (0.2, 1.1, -0.35)}
    )


@dataclasses.dataclass(frozen=True)
class OperatorSample:
    """One hand's tracking sample in WebXR coordinates."""

    wrist_position_m: np.ndarray
    """(3,) [m], WebXR reference space (y up)."""
    wrist_quat_xyzw: np.ndarray
    """(4,) x-y-z-w (WebXR order): the palm frame's orientation in the reference space."""
    keypoints_m: np.ndarray
    """(25, 3) [m], XRHand order, WebXR reference space."""


class SyntheticOperator:
    """Deterministic two-hand stream; `sample(t_s)` is a pure function of time."""

    def __init__(self, config: SyntheticOperatorConfig = SyntheticOperatorConfig()):
        self.config = config
        self._poses = {
            side: np.stack([pose_keypoints_palm(p, side, config.scale) for p in CALIBRATION_POSES])
            for side in joints.SIDES
        }

    def hand_palm(self, side: str, t_s: float) -> np.ndarray:
        """Palm-frame keypoints (25, 3) at time t: hold a pose, then blend (smoothstep) into the next."""
        period = self.config.pose_period_s
        n = len(CALIBRATION_POSES)
        phase = (t_s / period) % n
        i = int(phase)
        frac = phase - i
        a = 0.0 if frac < 0.5 else (frac - 0.5) * 2.0
        a = a * a * (3 - 2 * a)
        poses = self._poses[side]
        return (1 - a) * poses[i] + a * poses[(i + 1) % n]

    def wrist_pose(self, side: str, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) [m], R_world_palm (3, 3)) in WebXR coordinates."""
        c = self.config
        w = 2 * np.pi * t_s / c.circle_period_s
        sign = 1.0 if side == "right" else -1.0
        p = np.array(c.center_m[side]) + c.circle_radius_m * np.array(
            [sign * np.cos(w) - sign, np.sin(w), 0.0]
        )
        roll = c.rock_amplitude_rad * np.sin(0.7 * w)
        cr, sr = np.cos(roll), np.sin(roll)
        R_roll = np.array([[cr, -sr, 0.0], [sr, cr, 0.0], [0.0, 0.0, 1.0]])  # about the palm z (fingers)
        R = R_WEBXR_PALM_DOWN.copy()
        if side == "left":  # mirror the right hand's frame through the operator's sagittal plane (x -> -x)
            M = np.diag([-1.0, 1.0, 1.0])
            R = M @ R @ np.diag([1.0, -1.0, 1.0])
        return p, R @ R_roll

    def sample(self, t_s: float) -> dict[str, OperatorSample]:
        out = {}
        for side in joints.SIDES:
            p, R = self.wrist_pose(side, t_s)
            k = palm_to_world(self.hand_palm(side, t_s), p, R)
            out[side] = OperatorSample(p, wxyz_to_xyzw(wxyz_from_mat(R)), k)
        return out


def fingertips_of(keypoints: np.ndarray) -> np.ndarray:
    """(5, 3) fingertip rows of a (25, 3) keypoint array."""
    return np.asarray(keypoints)[list(FINGERTIP_KEYPOINTS)]
