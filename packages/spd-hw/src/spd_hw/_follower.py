"""The arm follower's control law: joint targets -> MIT commands, with every limit enforced.

Each follower tick (120 Hz), for the 6 arm joints:
    q_goal   = command clipped into the joint limits shrunk by `limit_margin_rad` (the one joint-limit clip
               between the leader or a command source and CAN: upstream targets arrive unclipped)
    q_ref   += clip(q_goal - q_ref, +-max_speed_rad_s * dt)   (velocity limit: the reference never moves
               faster than `max_speed_rad_s`, whatever the leader sends; it starts at the measured pose)
    v_ref    = (q_ref - q_ref_prev) / dt
    tau_ff   = gravity(q_measured) from `ArmDynamics` (hand payload included), clipped to +-`max_tau_nm`
    torque   the budget +-max_tau_nm is spent on damping kd |v_ref - dq| first (kd lowered if that alone
               exceeds it), then on tau_ff (clipped), then on stiffness: p_cmd = q_ref clipped to
               q_measured +- (max_tau_nm - |tau_ff| - damping) / kp. So the motor's kp (p - q) +
               kd (v - dq) + tau_ff is within +-max_tau_nm at the state it was computed for, and p_cmd
               lies between q_ref (inside the limits) and the measured q.
Safe state (see `watchdog`): kp = 0, kd = `damping_kd`, tau_ff = gravity at the last good reading.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from spd_hw._arm_model import ArmDynamics
from spd_sim import joints
from spd_sim.rates import FOLLOWER_HZ


@dataclasses.dataclass(frozen=True)
class FollowerConfig:
    """Per-joint (J1..J6) gains and limits. Gains suit the 480 Hz emulator and the real YAM Pro alike."""

    kp_nm_per_rad: tuple[float, ...] = (60.0, 60.0, 60.0, 40.0, 10.0, 10.0)
    kd_nm_s_per_rad: tuple[float, ...] = (3.0, 3.0, 3.0, 2.0, 0.3, 0.3)
    max_speed_rad_s: tuple[float, ...] = (2.0, 2.0, 2.0, 3.0, 3.0, 3.0)
    """Reference speed limits; well below the watchdog's out-of-range speed (8 rad/s)."""
    max_tau_nm: tuple[float, ...] = (20.0, 20.0, 20.0, 20.0, 7.0, 7.0)
    """Below the motors' T_MAX (28 Nm DM4340, 10 Nm DM4310)."""
    limit_margin_rad: float = 0.02
    damping_kd_nm_s_per_rad: tuple[float, ...] = (2.0, 2.0, 2.0, 1.5, 0.2, 0.2)
    gravity_comp: bool = True
    rate_hz: float = FOLLOWER_HZ


@dataclasses.dataclass
class MitCommand:
    """(6,) arrays in joint space for `DmArmDriver.set_mit`."""

    p_rad: np.ndarray
    v_rad_s: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau_nm: np.ndarray


class ArmFollower:
    def __init__(self, side: str, dynamics: ArmDynamics, config: FollowerConfig = FollowerConfig()):
        self.side = side
        self.config = config
        self.dynamics = dynamics
        lim = joints.JOINT_LIMITS_RAD[joints.arm_slice(side)]
        self.limits_rad = lim
        self.lo = lim[:, 0] + config.limit_margin_rad
        self.hi = lim[:, 1] - config.limit_margin_rad
        self.kp = np.array(config.kp_nm_per_rad)
        self.kd = np.array(config.kd_nm_s_per_rad)
        self.vmax = np.array(config.max_speed_rad_s)
        self.tmax = np.array(config.max_tau_nm)
        self.dt_s = 1.0 / config.rate_hz
        self.q_ref: np.ndarray | None = None
        self.last_good_q: np.ndarray | None = None

    def reset_reference(self, q_meas_rad: np.ndarray) -> None:
        self.q_ref = np.clip(q_meas_rad, self.lo, self.hi)

    def gravity(self, q_rad: np.ndarray) -> np.ndarray:
        if not self.config.gravity_comp:
            return np.zeros(6)
        return np.clip(self.dynamics.gravity_nm(q_rad), -self.tmax, self.tmax)

    def track(self, q_goal_rad: np.ndarray | None, q_meas: np.ndarray, dq_meas: np.ndarray) -> MitCommand:
        """One tick towards `q_goal_rad` (None: hold the current reference)."""
        if self.q_ref is None:
            self.reset_reference(q_meas)
        self.last_good_q = q_meas.copy()
        prev = self.q_ref.copy()
        if q_goal_rad is not None:
            goal = np.clip(q_goal_rad, self.lo, self.hi)
            step = np.clip(goal - self.q_ref, -self.vmax * self.dt_s, self.vmax * self.dt_s)
            self.q_ref = self.q_ref + step
        v_ref = (self.q_ref - prev) / self.dt_s
        # Torque budget, in order of priority: damping, gravity, stiffness.
        dv = v_ref - dq_meas
        kd = np.where(self.kd * np.abs(dv) > self.tmax, self.tmax / np.maximum(np.abs(dv), 1e-9), self.kd)
        damp = np.abs(kd * dv)
        tau_ff = np.clip(self.gravity(q_meas), -(self.tmax - damp), self.tmax - damp)
        budget = np.maximum(self.tmax - np.abs(tau_ff) - damp, 0.0)
        p = np.clip(self.q_ref, q_meas - budget / self.kp, q_meas + budget / self.kp)
        return MitCommand(p, v_ref, self.kp.copy(), kd, tau_ff)

    def damped(self) -> MitCommand:
        """The safe hold: no stiffness, damping, gravity feed-forward at the last good reading."""
        q = self.last_good_q if self.last_good_q is not None else np.zeros(6)
        tau_ff = self.gravity(q)
        zeros = np.zeros(6)
        return MitCommand(q.copy(), zeros, zeros, np.array(self.config.damping_kd_nm_s_per_rad), tau_ff)
