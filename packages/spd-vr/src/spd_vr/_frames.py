"""Frames, defined once: where the MuJoCo world sits in the headset's WebXR space.

MuJoCo world (see `spd_sim._robot`): z up, +x from the robot bases towards the operator side of the table,
+y the robot's left, table top at z = 0; quaternions w-x-y-z.
WebXR `local-floor` reference space: y up, -z forward (where the operator faced at session start), floor at
y = 0; quaternions x-y-z-w.

The operator stands where the robot's bases are and faces the same way as the arms (+x), which is exactly
spd-retarget's clutch convention (`spd_retarget._clutch.R_WORLD_WEBXR`): XR forward -z -> world +x, XR up
+y -> world +z, XR right +x -> world -y. The headset draws the world with this one rigid transform
(`SceneInfo.world_*`); hand poses go to the retargeter in XR coordinates and the clutch applies the same
rotation, so the robot's wrist moves the way the operator's hand moves in the rendered scene.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_retarget import R_WORLD_WEBXR, wxyz_from_mat, wxyz_to_xyzw

R_XR_WORLD = R_WORLD_WEBXR.T
"""WebXR <- MuJoCo world rotation (3, 3)."""


@dataclasses.dataclass(frozen=True)
class WorldPlacement:
    """Where the MuJoCo world origin (the table top, between the arm bases) sits in `local-floor` [m]."""

    origin_xr_m: tuple[float, float, float] = (0.0, 0.75, -0.05)
    """y = 0.75: table top at a standing operator's hip height (the floor geom at z = -0.75 lands on the
    real floor); z = -0.05: the arm bases just in front of the operator's chest."""

    def quat_xr_world_xyzw(self) -> tuple[float, float, float, float]:
        """Rotation WebXR <- world as x-y-z-w (for the client's root node)."""
        return tuple(float(x) for x in wxyz_to_xyzw(wxyz_from_mat(R_XR_WORLD)))

    def world_to_xr(self, p_world_m: np.ndarray) -> np.ndarray:
        """(..., 3) world points -> WebXR points."""
        return np.asarray(p_world_m) @ R_XR_WORLD.T + np.asarray(self.origin_xr_m)

    def xr_to_world(self, p_xr_m: np.ndarray) -> np.ndarray:
        """(..., 3) WebXR points -> world points."""
        return (np.asarray(p_xr_m) - np.asarray(self.origin_xr_m)) @ R_XR_WORLD
