"""`FingertipPositionsTask`: a mink task on the world positions of several sites at once.

Error (3k,) = stacked `p_site - p_target` [m]; Jacobian (3k, nv) = stacked translational site Jacobians. It is
the position part of k `mink.FrameTask`s (orientation cost 0) in one task: one residual instead of k, and
world-frame errors (a FrameTask's position error is in the site frame; the squared norm is the same).
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from spd_retarget._errors import InvalidInputError


class FingertipPositionsTask(mink.Task):
    """Drive k sites to k target points. `cost` [1/m] weights every coordinate, or per site with shape (k,)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        site_names: tuple[str, ...],
        cost: float | np.ndarray = 1.0,
        gain: float = 1.0,
        lm_damping: float = 0.0,
    ):
        self.k = len(site_names)
        self.site_ids = np.array([model.site(n).id for n in site_names])
        cost = np.broadcast_to(np.asarray(cost, dtype=np.float64), (self.k,))
        super().__init__(cost=np.repeat(cost, 3), gain=gain, lm_damping=lm_damping)
        self.target_m = np.zeros((self.k, 3))
        self._jac = np.zeros((3 * self.k, model.nv))

    def set_target(self, target_m: np.ndarray) -> None:
        """Targets (k, 3) [m] in the model's world frame."""
        target_m = np.asarray(target_m, dtype=np.float64)
        if target_m.shape != (self.k, 3):
            raise InvalidInputError(f"fingertip targets must have shape ({self.k}, 3), got {target_m.shape}")
        self.target_m = target_m.copy()

    def set_cost(self, cost: float | np.ndarray) -> None:
        self.cost = np.repeat(np.broadcast_to(np.asarray(cost, dtype=np.float64), (self.k,)), 3)

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        return (configuration.data.site_xpos[self.site_ids] - self.target_m).reshape(-1)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        m, d = configuration.model, configuration.data
        for i, sid in enumerate(self.site_ids):
            mujoco.mj_jacSite(m, d, self._jac[3 * i : 3 * i + 3], None, int(sid))
        return self._jac
