"""Target smoothing: exponential smoothing of poses and point sets, and ramps over large jumps.

`PoseSmoother.update(p, wxyz)` per tick:
    * If the new raw target lies more than `jump_threshold_m` (8 cm) from the last output, the output ramps
      to it linearly (slerp for the rotation) over `jump_ticks` ticks instead of jumping; the ramp's end
      follows the latest raw target while it runs.
    * Otherwise: `out += alpha * (raw - out)` (slerp by alpha for the rotation). alpha = 1 disables it.

alpha relates to a time constant tau by alpha = 1 - exp(-dt / tau); the default 0.5 at 60 Hz is tau ~ 24 ms.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_retarget._errors import InvalidInputError
from spd_retarget._quaternion import slerp_wxyz


@dataclasses.dataclass(frozen=True)
class SmoothingConfig:
    alpha: float = 0.5
    """Wrist pose smoothing factor per tick in (0, 1]; 1 = no smoothing."""
    fingertip_alpha: float = 0.6
    """Fingertip target smoothing factor per tick in (0, 1]."""
    jump_threshold_m: float = 0.08
    jump_ticks: int = 12
    """Ticks a ramp over a jump takes (12 at 60 Hz = 0.2 s)."""

    def __post_init__(self) -> None:
        for name in ("alpha", "fingertip_alpha"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise InvalidInputError(
                    f"SmoothingConfig.{name} must be in (0, 1], got {getattr(self, name)}"
                )
        if self.jump_ticks < 1 or self.jump_threshold_m <= 0:
            raise InvalidInputError("SmoothingConfig.jump_ticks must be >= 1 and jump_threshold_m > 0")


class PoseSmoother:
    """Smooths one pose stream. State: the last output pose and an optional ramp."""

    def __init__(self, p_m: np.ndarray, wxyz: np.ndarray, config: SmoothingConfig = SmoothingConfig()):
        self.config = config
        self.reset(p_m, wxyz)

    def reset(self, p_m: np.ndarray, wxyz: np.ndarray) -> None:
        self.p = np.asarray(p_m, dtype=np.float64).copy()
        self.q = np.asarray(wxyz, dtype=np.float64).copy()
        self._ramp: tuple[np.ndarray, np.ndarray, int] | None = None  # (start p, start q, ticks done)

    @property
    def ramping(self) -> bool:
        return self._ramp is not None

    def update(self, p_m: np.ndarray, wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        p_raw = np.asarray(p_m, dtype=np.float64)
        q_raw = np.asarray(wxyz, dtype=np.float64)
        if self._ramp is None and np.linalg.norm(p_raw - self.p) > c.jump_threshold_m:
            self._ramp = (self.p.copy(), self.q.copy(), 0)
        if self._ramp is not None:
            p0, q0, k = self._ramp
            k += 1
            t = k / c.jump_ticks
            self.p = p0 + t * (p_raw - p0)
            self.q = slerp_wxyz(q0, q_raw, t)
            self._ramp = None if k >= c.jump_ticks else (p0, q0, k)
            return self.p.copy(), self.q.copy()
        self.p = self.p + c.alpha * (p_raw - self.p)
        self.q = slerp_wxyz(self.q, q_raw, c.alpha)
        return self.p.copy(), self.q.copy()


class PointSmoother:
    """Exponential smoothing of a point set (e.g. fingertip targets (5, 3)); the first update passes through."""

    def __init__(self, alpha: float):
        self.alpha = alpha
        self.value: np.ndarray | None = None

    def reset(self, value: np.ndarray | None = None) -> None:
        self.value = None if value is None else np.asarray(value, dtype=np.float64).copy()

    def update(self, raw: np.ndarray) -> np.ndarray:
        raw = np.asarray(raw, dtype=np.float64)
        self.value = raw.copy() if self.value is None else self.value + self.alpha * (raw - self.value)
        return self.value.copy()
