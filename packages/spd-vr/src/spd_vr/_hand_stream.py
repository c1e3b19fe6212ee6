"""Hand streams without a headset, in the HANDS wire format: synthetic (spd-retarget's `SyntheticOperator`),
recorded (`.npz`), or built from wrist poses (the Viser gizmos). Used by the tests, the benchmark and the
`--viser` debug view; the server cannot tell them from a headset.

Recorded stream file (`.npz`): `t_s` (N,) float64 seconds from the start, `joints` (N, 2, 25, 7) float32 --
left, right; `HAND_JOINTS` order; px, py, pz, qx, qy, qz, qw in the WebXR `local-floor` frame (y up, x-y-z-w).
NaN rows mean "not tracked".
"""

from __future__ import annotations

import dataclasses
import os

import numpy as np

from spd_retarget import SyntheticOperator, palm_to_world, wxyz_from_mat, wxyz_to_xyzw
from spd_vr._frames import R_XR_WORLD, WorldPlacement
from spd_vr._messages import HAND_SIDES, NUM_HAND_JOINTS, HandsMessage

IDENTITY_HEAD = np.array([0.0, 1.6, 0.0, 0.0, 0.0, 0.0, 1.0], dtype=np.float32)
"""A standing operator's head at the origin, looking down -z (px, py, pz, qx, qy, qz, qw)."""


def joints_from_keypoints(keypoints_m: np.ndarray, wrist_quat_xyzw: np.ndarray) -> np.ndarray:
    """(25, 3) WebXR positions + one x-y-z-w wrist orientation -> (25, 7) joint poses (all joints share it)."""
    out = np.empty((NUM_HAND_JOINTS, 7), dtype=np.float32)
    out[:, :3] = keypoints_m
    out[:, 3:] = np.asarray(wrist_quat_xyzw)[None]
    return out


def synthetic_message(operator: SyntheticOperator, seq: int, t_s: float) -> HandsMessage:
    """Both hands of the synthetic operator at time `t_s`, as one HANDS frame."""
    sample = operator.sample(t_s)
    joints = {s: joints_from_keypoints(sample[s].keypoints_m, sample[s].wrist_quat_xyzw) for s in HAND_SIDES}
    return HandsMessage(seq, 1e3 * t_s, IDENTITY_HEAD.copy(), joints)


def message_from_wrists_world(
    seq: int,
    t_s: float,
    wrists_world: dict[str, tuple[np.ndarray, np.ndarray]],
    palm_keypoints_m: dict[str, np.ndarray],
    placement: WorldPlacement = WorldPlacement(),
) -> HandsMessage:
    """Hands placed at MuJoCo-world wrist poses (p (3,) [m], R_world_wrist (3, 3)), e.g. from gizmos.

    `palm_keypoints_m[side]` (25, 3) are in the palm frame (= the robot wrist site's frame, see
    `spd_retarget._keypoints`); both are converted to the WebXR frame the server expects from a headset.
    """
    joints: dict[str, np.ndarray | None] = {}
    for side in HAND_SIDES:
        if side not in wrists_world:
            joints[side] = None
            continue
        p_world, R_world_wrist = wrists_world[side]
        p_xr = placement.world_to_xr(np.asarray(p_world, dtype=np.float64))
        R_xr = R_XR_WORLD @ np.asarray(R_world_wrist, dtype=np.float64)
        keypoints = palm_to_world(palm_keypoints_m[side], p_xr, R_xr)
        joints[side] = joints_from_keypoints(keypoints, wxyz_to_xyzw(wxyz_from_mat(R_xr)))
    return HandsMessage(seq, 1e3 * t_s, IDENTITY_HEAD.copy(), joints)


@dataclasses.dataclass(frozen=True)
class RecordedHandStream:
    """A recorded stream (see module docstring). `message_at(t_s)` loops over the recording."""

    t_s: np.ndarray
    joints: np.ndarray

    @staticmethod
    def load(path: str | os.PathLike) -> RecordedHandStream:
        with np.load(path) as f:
            t, j = np.asarray(f["t_s"], dtype=np.float64), np.asarray(f["joints"], dtype=np.float32)
        if t.ndim != 1 or j.shape != (len(t), 2, NUM_HAND_JOINTS, 7) or len(t) == 0:
            raise ValueError(f"{path}: need t_s (N,) and joints (N, 2, 25, 7), got {t.shape}, {j.shape}")
        return RecordedHandStream(t - t[0], j)

    def save(self, path: str | os.PathLike) -> None:
        np.savez_compressed(path, t_s=self.t_s, joints=self.joints)

    @staticmethod
    def from_operator(
        operator: SyntheticOperator, duration_s: float, rate_hz: float = 60.0
    ) -> RecordedHandStream:
        t = np.arange(0.0, duration_s, 1.0 / rate_hz)
        joints = np.stack(
            [np.stack([synthetic_message(operator, 0, ti).joints[s] for s in HAND_SIDES]) for ti in t]
        )
        return RecordedHandStream(t, joints)

    def message_at(self, seq: int, t_s: float) -> HandsMessage:
        i = int(np.searchsorted(self.t_s, t_s % max(self.t_s[-1], 1e-9), side="right")) - 1
        row = self.joints[max(i, 0)]
        joints = {s: (None if np.isnan(row[k]).any() else row[k].copy()) for k, s in enumerate(HAND_SIDES)}
        return HandsMessage(seq, 1e3 * t_s, IDENTITY_HEAD.copy(), joints)
