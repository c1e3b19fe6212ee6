"""Wrist clutch: operator wrist motion -> robot wrist target as relative deltas from an anchor.

On engage (pedal pressed) the clutch anchors the operator's wrist pose (p_op0, R_op0) and the robot's wrist
target pose (p_ee0, R_ee0) -- the pose the robot was last commanded to, so engaging never moves the target.
While engaged:

    dp_world = scale * R_world_tracking @ (p_op - p_op0)                    translation in the world frame
    dR_world = R_world_tracking @ (R_op @ R_op0^T) @ R_world_tracking^T     operator rotation, world frame
    dR_ee    = R_ee0^T @ dR_world @ R_ee0                                   ... re-expressed in the EE frame
    target   = (p_ee0 + dp_world, R_ee0 @ dR_ee)

so turning the wrist about any axis turns the robot's wrist about the same world axis, whatever the
wrist's current orientation. Disengage freezes the target; re-engage re-anchors both sides at the current
operator pose and the frozen target, so the target continues from where it stopped: no jump. A lost wrist
sample while engaged holds the target and re-anchors on the next valid sample (also jump-free).

Frames: `R_world_tracking` maps the tracking frame (default WebXR: y up, -z forward) into the robot world
(z up, +x from the robot bases towards the operator side; see spd_sim._robot). The default assumes the
operator stands where the robot's base is and faces the same way as the arms (+x): XR forward -z -> +x,
XR up +y -> +z, XR right +x -> -y.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_retarget._errors import InvalidInputError
from spd_retarget._quaternion import mat_from_wxyz, normalized_wxyz, wxyz_from_mat

R_WORLD_WEBXR = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""Robot world <- WebXR reference space (columns: XR x, y, z axes in the world)."""


@dataclasses.dataclass(frozen=True)
class ClutchConfig:
    translation_scale: float = 1.0
    """Robot metres per operator metre."""
    R_world_tracking: tuple[tuple[float, ...], ...] = tuple(map(tuple, R_WORLD_WEBXR))


class WristClutch:
    """One side's clutch. `update` is called every tick; it returns the wrist target (p (3,) [m], wxyz (4,))."""

    def __init__(
        self, p_world_ee_m: np.ndarray, wxyz_world_ee: np.ndarray, config: ClutchConfig = ClutchConfig()
    ):
        R = np.asarray(config.R_world_tracking, dtype=np.float64)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise InvalidInputError("ClutchConfig.R_world_tracking must be a (3, 3) proper rotation matrix")
        self.config = config
        self._R_wt = R
        self.engaged = False
        self._anchor_op: tuple[np.ndarray, np.ndarray] | None = None
        self._anchor_ee: tuple[np.ndarray, np.ndarray] | None = None
        self.set_target(p_world_ee_m, wxyz_world_ee)

    def set_target(self, p_world_ee_m: np.ndarray, wxyz_world_ee: np.ndarray) -> None:
        """Replace the held target (e.g. after a reset of the robot); disengages."""
        self.target_p = np.asarray(p_world_ee_m, dtype=np.float64).copy()
        self.target_R = mat_from_wxyz(normalized_wxyz(wxyz_world_ee, "wxyz_world_ee"))
        self.engaged = False
        self._anchor_op = None

    @property
    def target(self) -> tuple[np.ndarray, np.ndarray]:
        """(p_world_target (3,) [m], wxyz_world_target (4,))."""
        return self.target_p.copy(), wxyz_from_mat(self.target_R)

    def update(
        self, engaged: bool, p_tracking_wrist_m: np.ndarray | None, wxyz_tracking_wrist: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance one tick. Wrist pose in the tracking frame (w-x-y-z), or None when tracking is lost."""
        valid = (
            p_tracking_wrist_m is not None
            and wxyz_tracking_wrist is not None
            and np.isfinite(np.sum(p_tracking_wrist_m) + np.sum(wxyz_tracking_wrist))  # NaN/inf anywhere
            and np.dot(wxyz_tracking_wrist, wxyz_tracking_wrist) > 1e-12
        )
        if not engaged or not valid:
            self._anchor_op = None  # disengaged or lost: hold; the next valid engaged tick re-anchors
            self.engaged = bool(engaged)
            return self.target
        p_op = np.asarray(p_tracking_wrist_m, dtype=np.float64)
        R_op = mat_from_wxyz(normalized_wxyz(wxyz_tracking_wrist, "wxyz_tracking_wrist"))
        if self._anchor_op is None:
            self._anchor_op = (p_op.copy(), R_op.copy())
            self._anchor_ee = (self.target_p.copy(), self.target_R.copy())
            # R_ee0 @ dR_ee = dR_world @ R_ee0 = R_wt @ R_op @ (R_op0^T @ R_wt^T @ R_ee0): keep the bracket.
            self._R_right = R_op.T @ self._R_wt.T @ self.target_R
        assert self._anchor_ee is not None
        p_op0, _ = self._anchor_op
        p_ee0, _ = self._anchor_ee
        self.target_p = p_ee0 + self.config.translation_scale * (self._R_wt @ (p_op - p_op0))
        self.target_R = self._R_wt @ R_op @ self._R_right
        self.engaged = True
        return self.target
