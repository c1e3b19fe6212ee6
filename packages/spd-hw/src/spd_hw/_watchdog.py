"""The arm's fail-safe watchdog: detects faults and sequences the safe state (damped hold, then torque off).

Faults (checked every follower tick, 120 Hz):
    stale_command   no leader command for `command_timeout_s` (after the first one)
    lost_feedback   a motor's last reply is older than `feedback_timeout_s` (100 ms) while at least
                    `feedback_min_unanswered` (3) commands to it went unanswered, or the servo thread has not
                    completed a cycle for `servo_stall_s`. The bound is in time, whatever rate the servo loop
                    reaches under load; requiring unanswered commands keeps a host stall (every thread of the
                    process descheduled, nothing sent) from reading as lost feedback: a stalled host is the
                    firmware timeout's job.
    motor_error     a motor reports an error state (0x8..0xE) or DISABLED while it should be enabled
    out_of_range    a reading outside the joint limits by more than `range_margin_rad`, a speed above
                    `max_speed_rad_s`, or a temperature above `max_temp_c`
    shutdown        the process is stopping (SIGTERM/SIGINT)
    internal        the driver's servo loop failed (its own fail-safe sequence is already sending damping, then
                    disable frames: `spd_hw._dm_driver`), or the arm controller's tick raised

Sequence: on the first fault the arm enters DAMPED (kp = 0, kd = `damping_kd`, gravity feed-forward at
the last good reading) on that same tick; after `damped_hold_s` it goes OFF (disable frames). Faults are
latched: only an explicit reset (pedal reset button, or restarting the process) leaves the safe state.

Bounds (documented in README and checked by tests with margin):
    detection <= timeout + 1 follower period (8.3 ms)       (stale_command; lost_feedback: 25 servo cycles)
    detection <= 1 servo period (4 ms) + 1 follower period  (motor_error, out_of_range)
    damped hold starts on the detecting tick; the servo thread sends it within 1 servo period (4 ms)
    torque off = damped start + `damped_hold_s` (+ 1 follower period)
    process death: no more frames; the firmware's 400 ms timeout damps the motors
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from spd_hw._dm_driver import DriverState
from spd_hw._dm_motor import MotorStatus
from spd_hw._messages import Safety

_log = logging.getLogger(__name__)

FAULT_CODES: dict[str, int] = {
    "none": 0,
    "stale_command": 1,
    "lost_feedback": 2,
    "motor_error": 3,
    "out_of_range": 4,
    "shutdown": 5,
    "internal": 6,
}
"""Fault reason -> code carried in `ArmState.fault` (recorded with the arm stream)."""


@dataclasses.dataclass(frozen=True)
class WatchdogConfig:
    command_timeout_s: float = 0.25
    """15 leader periods at 60 Hz."""
    feedback_timeout_s: float = 0.1
    """A motor whose last reply is older than this [s] (with unanswered commands) has lost feedback."""
    feedback_min_unanswered: int = 3
    """...provided at least this many commands to it went unanswered (nothing sent is not lost feedback)."""
    servo_stall_s: float = 0.5
    damped_hold_s: float = 0.5
    range_margin_rad: float = 0.15
    max_speed_rad_s: float = 8.0
    max_temp_c: float = 85.0


@dataclasses.dataclass
class WatchdogEvent:
    t_ns: int
    fault: str
    detail: str
    safety: int


class Watchdog:
    """State machine ACTIVE/WAITING -> DAMPED -> OFF with the fault reason."""

    def __init__(self, limits_rad: np.ndarray, config: WatchdogConfig = WatchdogConfig()):
        self.config = config
        self.limits_rad = np.asarray(limits_rad)
        self.safety = Safety.WAITING
        self.fault = "none"
        self.fault_detail = ""
        self.fault_t_ns = 0
        self.events: list[WatchdogEvent] = []

    @property
    def safe_state(self) -> bool:
        return self.safety in (Safety.DAMPED, Safety.OFF)

    def check(self, now_ns: int, last_command_ns: int, st: DriverState) -> str:
        """Return the fault found now ("none" if none) in a driver snapshot. Does not change state."""
        c = self.config
        q_rad, dq_rad_s, status = st.q_rad, st.dq_rad_s, st.status
        temps_c = np.maximum(st.temp_mosfet_c, st.temp_rotor_c)
        if st.fault:
            self.fault_detail = st.fault
            return "internal"
        age_ns = now_ns - st.last_reply_ns
        late = np.flatnonzero(
            (st.unanswered >= c.feedback_min_unanswered) & (age_ns > c.feedback_timeout_s * 1e9)
        )
        if len(late):
            self.fault_detail = (
                f"joints {[int(i) + 1 for i in late]}: no reply for {np.max(age_ns[late]) / 1e6:.0f} ms "
                f"({int(np.max(st.unanswered[late]))} commands unanswered)"
            )
            return "lost_feedback"
        if st.last_cycle_ns and now_ns - st.last_cycle_ns > c.servo_stall_s * 1e9:
            self.fault_detail = f"servo thread stalled for {(now_ns - st.last_cycle_ns) / 1e9:.3f} s"
            return "lost_feedback"
        bad = [i for i, s in enumerate(status) if int(s) != MotorStatus.OK]
        if bad:
            names = []
            for i in bad:
                try:
                    names.append(f"joint{i + 1}={MotorStatus(int(status[i])).name}")
                except ValueError:
                    names.append(f"joint{i + 1}={int(status[i]):#x}")
            self.fault_detail = ", ".join(names)
            return "motor_error"
        lo, hi = self.limits_rad[:, 0] - c.range_margin_rad, self.limits_rad[:, 1] + c.range_margin_rad
        if np.any(q_rad < lo) or np.any(q_rad > hi):
            self.fault_detail = f"position {np.round(q_rad, 3).tolist()} outside limits"
            return "out_of_range"
        if np.any(np.abs(dq_rad_s) > c.max_speed_rad_s):
            self.fault_detail = f"speed {np.round(dq_rad_s, 2).tolist()} above {c.max_speed_rad_s} rad/s"
            return "out_of_range"
        if np.any(temps_c > c.max_temp_c):
            self.fault_detail = f"temperature {temps_c.tolist()} above {c.max_temp_c} C"
            return "out_of_range"
        if last_command_ns and now_ns - last_command_ns > c.command_timeout_s * 1e9:
            self.fault_detail = f"no leader command for {(now_ns - last_command_ns) / 1e9:.3f} s"
            return "stale_command"
        return "none"

    def trip(self, now_ns: int, fault: str, detail: str = "") -> None:
        """Enter DAMPED with `fault` (no-op if already safe)."""
        if self.safe_state:
            return
        self.safety = Safety.DAMPED
        self.fault, self.fault_t_ns = fault, now_ns
        self.fault_detail = detail or self.fault_detail
        self._log(now_ns)

    def update(self, now_ns: int, fault: str) -> int:
        """Advance the state machine with the fault found this tick; return the safety code."""
        if fault != "none":
            self.trip(now_ns, fault)
        if self.safety == Safety.DAMPED and now_ns - self.fault_t_ns >= self.config.damped_hold_s * 1e9:
            self.safety = Safety.OFF
            self._log(now_ns)
        return self.safety

    def activate(self) -> None:
        if self.safety == Safety.WAITING:
            self.safety = Safety.ACTIVE

    def reset(self, now_ns: int) -> None:
        """Leave the safe state (operator reset); the arm waits for a fresh command."""
        self.safety, self.fault, self.fault_detail = Safety.WAITING, "none", ""
        self.events.append(WatchdogEvent(now_ns, "reset", "", self.safety))
        _log.warning("watchdog reset by operator")

    def _log(self, now_ns: int) -> None:
        self.events.append(WatchdogEvent(now_ns, self.fault, self.fault_detail, self.safety))
        _log.error("arm %s: %s (%s)", Safety.NAMES[self.safety], self.fault, self.fault_detail)
