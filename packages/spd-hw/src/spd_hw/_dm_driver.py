"""The DM arm driver: one CAN bus, up to six motors, an internal servo thread at 250 Hz.

The servo thread sends the latest MIT command to every motor each cycle (or disable frames when the
driver is off) and decodes replies in between. Everything the follower sees (`state()`) is in joint space:
`q = direction * (unwrapped motor position - zero_offset)`.

Reply checks (a frame failing one is counted in `garbage_frames` and ignored): standard 11-bit data frame,
8 bytes, arbitration id = a motor's id + 0x10, d0's low nibble = that motor's id, a known state nibble, and
an unwrapped position within `max_jump_rad` of the previous reading. Frames for other ids are ignored
(counted in `foreign_frames`). The motors' own 400 ms command timeout stays on: if this process stops
sending, the firmware damps the arm by itself.

Commands: `set_mit` refuses a command that is not finite or not one row of 5 numbers per motor (counted in
`rejected_commands`, logged with its `source`); the last good command keeps being sent.

Fail-safe (the servo loop cannot die silently): any exception in the servo loop, or `failsafe(reason)` from
the controller, switches the servo thread to its fail-safe sequence, built only from frames packed in
advance: damping frames to every motor (kp = 0, kd = `set_failsafe_kd`, feed-forward of the last good
command) from the cycle of the fault, then disable frames from `failsafe_damped_s` later, every cycle until
`close()`. `state().fault` names the fault (the watchdog reports it as `internal`); it latches until the
process restarts. Bounds: the first damping frames leave within one servo period (4 ms) of the exception,
disable frames `failsafe_damped_s` (0.5 s) + 4 ms after it (`tests/test_fault_response.py` measures both on
the bus).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Sequence

import can
import numpy as np

from spd_hw import _dm_motor as dm_motor
from spd_hw._can_bus import check_bus_bandwidth
from spd_hw._dm_motor import MotorSpec, MotorStatus
from spd_hw._errors import CanBusError, ConfigError, MotorFault
from spd_sim.rates import SERVO_HZ

_log = logging.getLogger(__name__)
_KNOWN_STATUS = frozenset(int(s) for s in MotorStatus)


@dataclasses.dataclass(frozen=True)
class DriverConfig:
    servo_hz: float = SERVO_HZ
    bitrate: int = 1_000_000
    max_bus_load: float = 0.7
    max_jump_rad: float = 0.5
    """A reply whose position moved more than this since the previous one is implausible (at 30 rad/s,
    the fastest DM4310, a motor moves 0.12 rad per 4 ms cycle)."""
    enable_timeout_s: float = 1.0
    failsafe_damped_s: float = 0.5
    """Fail-safe sequence: damping frames for this long [s], then disable frames."""


@dataclasses.dataclass
class DriverState:
    """A snapshot, joint space, (n,) arrays. `last_reply_ns` is monotonic ns (0 = never)."""

    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    tau_nm: np.ndarray
    status: np.ndarray
    temp_mosfet_c: np.ndarray
    temp_rotor_c: np.ndarray
    last_reply_ns: np.ndarray
    unanswered: np.ndarray
    """(n,) commands (or special frames) sent to each motor since its last accepted reply."""
    last_cycle_ns: int
    """Monotonic time the servo thread last completed a send cycle (0 = never)."""
    replies: int
    commands_sent: int
    garbage_frames: int
    foreign_frames: int
    tx_errors: int
    mode: str
    fault: str = ""
    """Why the servo thread is in its fail-safe sequence ("" = it is not)."""
    rejected_commands: int = 0
    """`set_mit` calls refused (non-finite or out-of-shape)."""


class DmArmDriver:
    """Drive `motors` on `bus`. Call `enable()`, then `set_mit()` from any thread; `close()` at the end."""

    def __init__(self, bus: can.BusABC, motors: Sequence[MotorSpec], config: DriverConfig = DriverConfig()):
        if not motors:
            raise ConfigError("a DM driver needs at least one motor")
        ids = [m.can_id for m in motors]
        if len(set(ids)) != len(ids) or not all(0 < i < 0x10 for i in ids):
            raise ConfigError(f"motor CAN ids must be unique and within 0x01..0x0F, got {ids}")
        check_bus_bandwidth(len(motors), config.servo_hz, config.bitrate, config.max_bus_load)
        self.bus = bus
        self.motors = tuple(motors)
        self.config = config
        n = len(motors)
        self._by_reply_id = {m.reply_id: i for i, m in enumerate(motors)}
        self._unwrap = [dm_motor.MultiTurnUnwrapper(m.limits.p_max_rad) for m in motors]
        self._lock = threading.Lock()
        self._cmd = np.zeros((n, 5))  # joint space: p_rad, v_rad_s, kp, kd, tau_nm
        self._mode = "idle"  # idle (send nothing) | mit | off (send disable frames)
        self._pending: list[tuple[int, bytes]] = []
        self._state = DriverState(
            q_rad=np.zeros(n),
            dq_rad_s=np.zeros(n),
            tau_nm=np.zeros(n),
            status=np.zeros(n, np.uint8),
            temp_mosfet_c=np.zeros(n, np.float32),
            temp_rotor_c=np.zeros(n, np.float32),
            last_reply_ns=np.zeros(n, np.int64),
            unanswered=np.zeros(n, np.int64),
            last_cycle_ns=0,
            replies=0,
            commands_sent=0,
            garbage_frames=0,
            foreign_frames=0,
            tx_errors=0,
            mode="idle",
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._servo, name="dm-servo", daemon=True)
        self.cycles = 0
        self.overruns = 0
        self._failsafe_kd = np.ones(n)
        self._fault = ""
        self.failsafe_damped_ns = 0
        """Monotonic time the first fail-safe damping frames were sent (0 = never)."""
        self.failsafe_disabled_ns = 0
        """Monotonic time the first fail-safe disable frames were sent (0 = never)."""
        self._last_tau = np.zeros(n)
        """Feed-forward [Nm] (joint space) of the last MIT command sent: the fail-safe damping frames carry it."""
        self._damp_frames = self._pack_damping(np.zeros(n))
        self._thread.start()

    # Commands (joint space) -------------------------------------------------------------------------
    def set_mit(self, p_rad, v_rad_s, kp, kd, tau_nm, source: str = "controller") -> bool:
        """Latest-value-wins MIT command for all motors (joint space); sent every servo cycle. A command that
        is not finite, or not broadcastable to (n,) per quantity, is refused (False, counted, logged with
        `source`): the last good command stays."""
        n = len(self.motors)
        try:
            cmd = np.stack(np.broadcast_arrays(p_rad, v_rad_s, kp, kd, tau_nm), axis=1).astype(float)
            ok = cmd.shape == (n, 5) and bool(np.all(np.isfinite(cmd)))
        except (ValueError, TypeError):
            ok = False
        if not ok:
            with self._lock:
                self._state.rejected_commands += 1
                k = self._state.rejected_commands
            if k == 1 or k % 100 == 0:
                _log.error(
                    "DM driver: refused command #%d from %s (non-finite or not (%d,) per field)", k, source, n
                )
            return False
        with self._lock:
            self._cmd[:] = cmd
            if self._mode not in ("off", "failsafe"):
                self._mode = "mit"
        return True

    def set_failsafe_kd(self, kd_nm_s_per_rad) -> None:
        """Damping [Nm s/rad] per motor of the fail-safe sequence (default 1.0); the follower's damped hold."""
        kd = np.broadcast_to(np.asarray(kd_nm_s_per_rad, float), (len(self.motors),)).copy()
        if not np.all(np.isfinite(kd)) or np.any(kd < 0):
            raise ConfigError(f"fail-safe kd must be finite and >= 0 Nm s/rad, got {kd.tolist()}")
        with self._lock:
            self._failsafe_kd = kd
            self._damp_frames = self._pack_damping(self._cmd[:, 4])

    def failsafe(self, reason: str) -> None:
        """Enter the fail-safe sequence now (damping, then disabled), from any thread; latches."""
        with self._lock:
            if not self._fault:
                self._fault = reason
                self._mode = "failsafe"
        _log.error("DM driver fail-safe: %s", reason)

    def _pack_damping(self, tau_nm: np.ndarray) -> list[bytes]:
        """Damping frames (kp 0, kd fail-safe, feed-forward `tau_nm` joint space), packed in advance."""
        frames = []
        for i, m in enumerate(self.motors):
            tau = float(tau_nm[i]) if np.isfinite(tau_nm[i]) else 0.0
            frames.append(
                dm_motor.pack_mit(
                    m.zero_offset_rad, 0.0, 0.0, float(self._failsafe_kd[i]), m.direction * tau, m.limits
                )
            )
        return frames

    def enable(self) -> None:
        """Enable every motor and wait until all reply OK; `MotorFault` lists those that do not (or names the
        latched fail-safe fault: only a new driver, i.e. a restarted arm process, leaves it)."""
        with self._lock:
            if self._fault:
                raise MotorFault(
                    f"DM driver in its fail-safe sequence ({self._fault}); restart the arm process"
                )
            self._mode = "idle"
            self._pending += [(m.can_id, dm_motor.ENABLE) for m in self.motors]
        t_end = time.monotonic() + self.config.enable_timeout_s
        while time.monotonic() < t_end:
            st = self.state()
            if np.all(st.status == MotorStatus.OK) and np.all(st.last_reply_ns > 0):
                # Hold where we are until the follower commands something.
                self.set_mit(st.q_rad, 0.0, 0.0, 0.0, 0.0)
                return
            time.sleep(0.01)
        st = self.state()
        bad = [
            f"{m.joint} (id {m.can_id:#x}, status {_status_name(s)})"
            for m, s, t in zip(self.motors, st.status, st.last_reply_ns)
            if s != MotorStatus.OK or t == 0
        ]
        raise MotorFault(f"motors not enabled after {self.config.enable_timeout_s} s: {', '.join(bad)}")

    def disable(self) -> None:
        """Torque off: disable frames to every motor, every cycle from now on."""
        with self._lock:
            if self._mode != "failsafe":  # the fail-safe sequence disables on its own schedule
                self._mode = "off"

    def clear_errors(self) -> None:
        with self._lock:
            self._pending += [(m.can_id, dm_motor.CLEAR_ERROR) for m in self.motors]

    def state(self) -> DriverState:
        with self._lock:
            s = self._state
            return dataclasses.replace(
                s,
                q_rad=s.q_rad.copy(),
                dq_rad_s=s.dq_rad_s.copy(),
                tau_nm=s.tau_nm.copy(),
                status=s.status.copy(),
                temp_mosfet_c=s.temp_mosfet_c.copy(),
                temp_rotor_c=s.temp_rotor_c.copy(),
                last_reply_ns=s.last_reply_ns.copy(),
                unanswered=s.unanswered.copy(),
                mode=self._mode,
                fault=self._fault,
            )

    def close(self, disable: bool = True) -> None:
        """Stop the servo thread (after sending disable frames if `disable`)."""
        if disable and not self._stop.is_set():
            for m in self.motors:
                self._send(m.can_id, dm_motor.DISABLE)
        self._stop.set()
        self._thread.join(timeout=1.0)

    # Servo thread --------------------------------------------------------------------------------------
    def _send(self, arb_id: int, data: bytes) -> None:
        try:
            self.bus.send(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False), timeout=0.001)
            self._state.commands_sent += 1
        except (can.CanError, OSError) as e:
            self._state.tx_errors += 1
            if self._state.tx_errors in (1, 100, 10_000):
                _log.warning("CAN send failed (%d so far): %s", self._state.tx_errors, e)

    def _servo(self) -> None:
        try:
            self._servo_loop()
        except BaseException as e:  # whatever broke the loop, the motors must go safe
            _log.exception("DM servo loop failed: entering the fail-safe sequence")
            with self._lock:
                self._fault = self._fault or f"servo loop: {type(e).__name__}: {e}"
                self._mode = "failsafe"
        if self._fault:
            self._failsafe_loop()

    def _servo_loop(self) -> None:
        period_ns = round(1e9 / self.config.servo_hz)
        deadline = time.monotonic_ns()
        while not self._stop.is_set():
            with self._lock:
                mode, cmd, pending = self._mode, self._cmd.copy(), self._pending
                self._pending = []
            if mode == "failsafe":
                return
            for arb_id, data in pending:
                self._send(arb_id, data)
            sent = np.zeros(len(self.motors), np.int64)
            for arb_id, _ in pending:
                for i, m in enumerate(self.motors):
                    sent[i] += m.can_id == arb_id
            for i, m in enumerate(self.motors):
                sent[i] += mode in ("mit", "off")
                if mode == "mit":
                    p, v, kp, kd, tau = cmd[i]
                    d = m.direction
                    data = dm_motor.pack_mit(d * p + m.zero_offset_rad, d * v, kp, kd, d * tau, m.limits)
                    self._send(m.can_id, data)
                elif mode == "off":
                    self._send(m.can_id, dm_motor.DISABLE)
            with self._lock:
                self._state.unanswered += sent
                self._state.last_cycle_ns = time.monotonic_ns()
                if mode == "mit":  # the feed-forward a fail-safe damping frame would carry
                    self._last_tau = cmd[:, 4]
            self.cycles += 1
            deadline += period_ns
            self._receive_until(deadline)
            late = time.monotonic_ns() - deadline
            if late > period_ns // 2:  # sending or decoding ate into the next cycle: skip it
                missed = late // period_ns + 1
                self.overruns += int(missed)
                deadline += int(missed) * period_ns

    def _failsafe_loop(self) -> None:
        """Damping frames every cycle for `failsafe_damped_s`, then disable frames until `close()`."""
        try:
            damp = self._pack_damping(self._last_tau)
        except Exception:  # fall back to the frames packed in advance (no feed-forward)
            damp = self._damp_frames
        period_s = 1.0 / self.config.servo_hz
        t0 = time.monotonic_ns()
        while not self._stop.is_set():
            damped = time.monotonic_ns() - t0 < self.config.failsafe_damped_s * 1e9
            for i, m in enumerate(self.motors):
                self._send(m.can_id, damp[i] if damped else dm_motor.DISABLE)
            now = time.monotonic_ns()
            if damped and not self.failsafe_damped_ns:
                self.failsafe_damped_ns = now
            if not damped and not self.failsafe_disabled_ns:
                self.failsafe_disabled_ns = now
            with self._lock:
                self._state.last_cycle_ns = now
            self.cycles += 1
            try:
                self._receive_until(now + round(period_s * 1e9))
            except Exception:  # keep sending safe frames whatever the replies do
                time.sleep(period_s)

    def _receive_until(self, deadline_ns: int) -> None:
        while True:
            timeout_s = (deadline_ns - time.monotonic_ns()) * 1e-9
            if timeout_s <= 0:
                return
            try:
                msg = self.bus.recv(timeout=timeout_s)
            except (can.CanError, OSError):
                self._state.garbage_frames += 1
                continue
            if msg is None:
                return
            self._handle(msg)

    def _handle(self, msg: can.Message) -> None:
        i = self._by_reply_id.get(msg.arbitration_id)
        if msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id:
            self._state.garbage_frames += 1
            return
        if i is None:
            self._state.foreign_frames += 1
            return
        m = self.motors[i]
        data = bytes(msg.data)
        if len(data) != 8 or (data[0] & 0xF) != (m.can_id & 0xF) or (data[0] >> 4) not in _KNOWN_STATUS:
            self._state.garbage_frames += 1
            return
        r = dm_motor.unpack_reply(data, m.limits)
        unwrapper = self._unwrap[i]
        saved = (unwrapper.turns, unwrapper.last)
        p = unwrapper.update(r.p_rad)
        q = m.direction * (p - m.zero_offset_rad)
        with self._lock:
            s = self._state
            if s.last_reply_ns[i] and abs(q - s.q_rad[i]) > self.config.max_jump_rad:
                unwrapper.turns, unwrapper.last = saved
                s.garbage_frames += 1
                return
            s.q_rad[i] = q
            s.dq_rad_s[i] = m.direction * r.v_rad_s
            s.tau_nm[i] = m.direction * r.tau_nm
            s.status[i] = r.status
            s.temp_mosfet_c[i] = r.temp_mosfet_c
            s.temp_rotor_c[i] = r.temp_rotor_c
            s.last_reply_ns[i] = time.monotonic_ns()
            s.unanswered[i] = 0
            s.replies += 1


def _status_name(code: int) -> str:
    try:
        return MotorStatus(int(code)).name
    except ValueError:
        return f"unknown {int(code):#x}"


def status_name(code: int) -> str:
    """Name of a reply state code (`OK`, `OVER_CURRENT`, ...)."""
    return _status_name(code)


__all__ = ["CanBusError", "DmArmDriver", "DriverConfig", "DriverState", "status_name"]
