"""Safety filter for policy commands: clip into the joint limits, then limit each joint's speed.

    clamp = JointSpeedClamp(arm_rad_s=2.0, hand_rad_s=6.0)
    safe, n_clamped = clamp.safe_command(a_rad, prev_rad, dt_s=1 / 30)

Per policy step of `dt_s` [s], for every joint j of the 56-D command (`spd_sim.joints` order):

    a_j   = clip(a_j, lower_j, upper_j)                               joint limits [rad]
    out_j = prev_j + clip(a_j - prev_j, -v_j * dt_s, +v_j * dt_s)     v_j = arm or hand limit [rad/s]

so a command never leaves the joint range or moves faster than the limit from the previous command, whatever
the policy sends. A non-finite `a_j` (NaN, inf) holds `prev_j` and counts as changed: NaN never leaves here. It is the policy-side layer; on the real robot spd-hw's followers (reference speed,
torque budget) and watchdogs stay the fail-safe behind it. The policy node (`spd deploy --real`) and the
sim rollout (`spd_vr._policy_rollout`) both filter through it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_hw._errors import ConfigError
from spd_sim import joints


@dataclasses.dataclass(frozen=True)
class JointSpeedClamp:
    """|out[t] - out[t-1]| <= limit * dt per joint; arm and hand limits in [rad/s]."""

    arm_rad_s: float = 2.0
    hand_rad_s: float = 6.0

    def __post_init__(self) -> None:
        for name in ("arm_rad_s", "hand_rad_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(f"JointSpeedClamp.{name} must be a positive speed in rad/s, got {v!r}")

    def limits_rad_s(self) -> np.ndarray:
        """(56,) speed limit per joint [rad/s]."""
        v = np.full(joints.NUM_JOINTS, self.hand_rad_s)
        for side in joints.SIDES:
            v[joints.arm_slice(side)] = self.arm_rad_s
        return v

    def apply(self, a_rad: np.ndarray, prev_rad: np.ndarray, dt_s: float) -> np.ndarray:
        """`a_rad` with each joint's step from `prev_rad` limited to limit * `dt_s` (no joint-limit clip)."""
        step = self.limits_rad_s() * dt_s
        prev = np.asarray(prev_rad, np.float64)
        return prev + np.clip(np.asarray(a_rad, np.float64) - prev, -step, step)

    def safe_command(self, a_rad: np.ndarray, prev_rad: np.ndarray, dt_s: float) -> tuple[np.ndarray, int]:
        """(command (56,) [rad], joints the speed limit changed): `a_rad` clipped into the joint limits, then
        speed-limited against the previous command `prev_rad` over `dt_s` [s]."""
        raw = np.asarray(a_rad, np.float64)
        prev = np.asarray(prev_rad, np.float64)
        bad = ~np.isfinite(raw)
        a = joints.clip_to_limits(np.where(bad, prev, raw))
        safe = self.apply(a, prev, dt_s)
        return safe, int(np.count_nonzero((np.abs(safe - a) > 1e-9) | bad))
