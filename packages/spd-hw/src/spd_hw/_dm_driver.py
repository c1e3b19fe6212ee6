"""The DM arm driver: one CAN bus, up to six motors, an internal servo thread at 250 Hz.

The servo thread sends the latest MIT command to every motor each cycle (or disable frames when the
driver is off) and decodes replies in between. Everything the follower sees (`state()`) is in joint space:
`q = direction * (unwrapped motor position - zero_offset)`.

Reply checks (a frame failing one is counted in `garbage_frames` and ignored): standard 11-bit data frame,
8 bytes, arbitration id = a motor's id + 0x10, d0's low nibble = that motor's id, a known state nibble, and
an unwrapped position within `max_jump_rad` of the previous reading. Frames for other ids are ignored
(counted in `foreign_frames`). The motors' own 400 ms command timeout stays on: if this process stops
sending, the firmware damps the arm by itself.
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
        self._thread.start()

    # Commands (joint space) -------------------------------------------------------------------------
    def set_mit(self, p_rad, v_rad_s, kp, kd, tau_nm) -> None:
        """Latest-value-wins MIT command for all motors (joint space); sent every servo cycle."""
        cmd = np.stack(np.broadcast_arrays(p_rad, v_rad_s, kp, kd, tau_nm), axis=1).astype(float)
        with self._lock:
            self._cmd[:] = cmd
            if self._mode != "off":
                self._mode = "mit"

    def enable(self) -> None:
        """Enable every motor and wait until all reply OK; `MotorFault` lists those that do not."""
        with self._lock:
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
        period_ns = round(1e9 / self.config.servo_hz)
        deadline = time.monotonic_ns()
        try:
            while not self._stop.is_set():
                with self._lock:
                    mode, cmd, pending = self._mode, self._cmd.copy(), self._pending
                    self._pending = []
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
                self.cycles += 1
                deadline += period_ns
                self._receive_until(deadline)
                late = time.monotonic_ns() - deadline
                if late > period_ns // 2:  # sending or decoding ate into the next cycle: skip it
                    missed = late // period_ns + 1
                    self.overruns += int(missed)
                    deadline += int(missed) * period_ns
        except Exception:  # pragma: no cover - the follower sees stale feedback and goes safe
            _log.exception("DM servo thread crashed")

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
