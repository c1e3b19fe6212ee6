"""Fault -> safe state, seen on the (python-can virtual) bus: what frames reach the motors, in what order.

A monitor on the arm's virtual channel records every frame the driver sends. For each fault (stale leader
command, lost CAN feedback, motor error, over-temperature, an exception inside the servo loop) the test
checks that every motor gets damping frames (MIT, kp = 0, kd > 0) and afterwards only disable frames, and
records the measured fault-to-frame times [ms] (reported in the README's fault table; not asserted against
wall-clock bounds: a shared box stalls). Bad commands (NaN, inf, wrong shape) never reach the bus: the frames
keep carrying the last good command."""

from __future__ import annotations

import json
import os
import threading
import time

import can
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spd_hw import _dm_motor as dm_motor
from spd_hw._arm_model import ArmDynamics, arm_model
from spd_hw._arm_node import ArmController
from spd_hw._dm_driver import DmArmDriver, DriverConfig
from spd_hw._emulator import DmMotorEmulator
from spd_hw._follower import ArmFollower, FollowerConfig
from spd_hw._messages import Safety
from spd_hw._watchdog import Watchdog, WatchdogConfig
from spd_sim import joints

MOTORS = dm_motor.YAM_PRO_MOTORS
CMD_IDS = {m.can_id: i for i, m in enumerate(MOTORS)}
MEASURED: dict[str, dict[str, float]] = {}
"""fault -> {"damped_ms", "off_ms"}: written to $SPD_FAULT_TIMES_JSON when set (README figures)."""


@pytest.fixture(scope="module")
def left_arm():
    return arm_model("left")


class _Monitor:
    """Every frame on a virtual channel: (time.time() at send [s], arbitration id, data)."""

    def __init__(self, channel: str):
        self.bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.frames: list[tuple[float, int, bytes]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.bus.recv(timeout=0.01)
            if msg is not None and msg.arbitration_id in CMD_IDS and not msg.is_extended_id:
                self.frames.append((msg.timestamp, msg.arbitration_id, bytes(msg.data)))

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.bus.shutdown()

    def since(self, t_s: float) -> list[tuple[float, int, bytes]]:
        return [f for f in list(self.frames) if f[0] >= t_s]


def _kind(arb_id: int, data: bytes) -> str:
    if data == dm_motor.DISABLE:
        return "disable"
    if data[:7] == b"\xff" * 7:
        return "special"
    _p, _v, kp, kd, _tau = dm_motor.unpack_mit(data, MOTORS[CMD_IDS[arb_id]].limits)
    return "damping" if kp == 0 and kd > 0 else "mit"


def _safe_sequence(frames) -> tuple[float, float]:
    """(time all motors had a damping frame, time all had a disable frame) [s]; asserts the order per motor:
    after the first damping frame only damping or disable frames, after the first disable only disable."""
    first_damp, first_off = {}, {}
    for t, arb, data in frames:
        k = _kind(arb, data)
        if arb in first_off:
            assert k == "disable", f"motor {arb:#x}: {k} frame after the disable frames"
        elif arb in first_damp:
            assert k in ("damping", "disable"), f"motor {arb:#x}: {k} frame after the damping frames"
        if k == "damping":
            first_damp.setdefault(arb, t)
        elif k == "disable":
            assert arb in first_damp, f"motor {arb:#x}: disabled without damping first"
            first_off.setdefault(arb, t)
    assert set(first_damp) == set(CMD_IDS), f"damping frames reached only {sorted(first_damp)}"
    assert set(first_off) == set(CMD_IDS), f"disable frames reached only {sorted(first_off)}"
    return max(first_damp.values()), max(first_off.values())


EMULATOR_WATCHDOG = WatchdogConfig(feedback_timeout_s=0.3)
"""Rigs whose fault is not lost feedback: the emulator thread can starve for 100+ ms on a loaded box."""


class _Rig:
    def __init__(self, arm, name: str, watchdog: WatchdogConfig = EMULATOR_WATCHDOG):
        ch = f"spd-fault-{name}-{os.getpid()}"
        self.emu = DmMotorEmulator(can.Bus(interface="virtual", channel=ch), MOTORS, arm).start()
        self.drv = DmArmDriver(can.Bus(interface="virtual", channel=ch), MOTORS, DriverConfig())
        follower = ArmFollower("left", ArmDynamics(arm), FollowerConfig())
        self.ctl = ArmController(
            "left", self.drv, follower, Watchdog(joints.JOINT_LIMITS_RAD[joints.LEFT_ARM], watchdog)
        )
        self.monitor = _Monitor(ch)
        self.ctl.start()
        self.home = self.drv.state().q_rad

    def run(self, seconds: float, command: bool = True) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            if command:
                self.ctl.command(self.home, time.monotonic_ns())
            self.ctl.tick()
            time.sleep(1 / 120)

    def run_until_off(self, command: bool, timeout_s: float = 10.0) -> None:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end and not (
            self.ctl.watchdog.safety == Safety.OFF or getattr(self.drv, "failsafe_disabled_ns", 0)
        ):
            self.run(0.05, command)
        self.run(0.1, command)  # a few cycles of disable frames

    def close(self) -> None:
        self.monitor.close()
        self.drv.close()
        self.emu.stop()
        self.drv.bus.shutdown(), self.emu.bus.shutdown()


def _record(fault: str, t_fault_s: float, rig: _Rig) -> tuple[float, float]:
    t_damp, t_off = _safe_sequence(rig.monitor.since(t_fault_s))
    MEASURED[fault] = {"damped_ms": (t_damp - t_fault_s) * 1e3, "off_ms": (t_off - t_fault_s) * 1e3}
    out = os.environ.get("SPD_FAULT_TIMES_JSON")
    if out:
        with open(out, "w") as f:
            json.dump(MEASURED, f, indent=1)
    print(
        f"{fault}: damping on the bus {MEASURED[fault]['damped_ms']:.1f} ms, disable {MEASURED[fault]['off_ms']:.1f} ms"
    )
    return t_damp, t_off


@pytest.mark.parametrize("fault", ["stale_command", "lost_feedback", "motor_error", "over_temperature"])
def test_each_watchdog_fault_puts_damping_then_disable_frames_on_the_bus(left_arm, fault):
    wd = WatchdogConfig() if fault == "lost_feedback" else EMULATOR_WATCHDOG  # hardware bound where tested
    rig = _Rig(left_arm, fault, wd)
    try:
        rig.run(0.4)
        assert rig.ctl.watchdog.safety == Safety.ACTIVE
        t_fault = time.time()
        if fault == "stale_command":
            t_fault = rig.ctl.last_command_ns  # the fault is the last command getting old
            t_fault = time.time() - (time.monotonic_ns() - t_fault) / 1e9 + wd.command_timeout_s
        elif fault == "lost_feedback":
            rig.emu.drop_feedback = True
        elif fault == "motor_error":
            rig.emu.inject_error(2, dm_motor.MotorStatus.OVER_CURRENT)
        else:
            rig.emu.heat(3, wd.max_temp_c + 10)
        rig.run_until_off(command=fault != "stale_command")
        expected = "out_of_range" if fault == "over_temperature" else fault
        assert rig.ctl.watchdog.fault == expected
        t_damp, t_off = _record(fault, t_fault, rig)
        assert t_off - t_damp >= wd.damped_hold_s - 0.05  # the damped hold lasts its documented time
    finally:
        rig.close()


def test_an_exception_in_the_servo_loop_sends_damping_then_disable_frames_and_is_reported(left_arm):
    rig = _Rig(left_arm, "servo_exception")
    try:
        rig.run(0.4)
        original = rig.drv._receive_until

        def broken(deadline_ns):
            rig.drv._receive_until = original
            raise RuntimeError("injected fault in the servo loop")

        t_fault = time.time()
        rig.drv._receive_until = broken
        rig.run_until_off(command=True)
        st = rig.drv.state()
        assert "injected fault" in st.fault and st.mode == "failsafe"
        assert rig.ctl.watchdog.fault == "internal" and rig.ctl.watchdog.safe_state
        t_damp, t_off = _record("servo_exception", t_fault, rig)
        assert t_off - t_damp >= DriverConfig().failsafe_damped_s - 0.05
        rig.ctl.command(rig.home + 0.1, time.monotonic_ns())  # commands no longer reach the motors
        rig.run(0.1)
        assert all(_kind(a, d) == "disable" for _t, a, d in rig.monitor.since(time.time() - 0.05))
    finally:
        rig.close()


_bad_value = st.sampled_from([np.nan, np.inf, -np.inf])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    field=st.integers(0, 4),
    joint=st.integers(0, 5),
    value=_bad_value,
    wrong_shape=st.sampled_from([None, (5,), (7,), (6, 2)]),
)
def test_a_non_finite_or_out_of_shape_driver_command_never_reaches_the_bus(
    shared_rig, field, joint, value, wrong_shape
):
    rig = shared_rig
    drv = rig.drv
    good = [rig.home.copy(), np.zeros(6), np.full(6, 20.0), np.full(6, 1.0), np.zeros(6)]
    drv.set_mit(*good)

    def want(i: int) -> bytes:
        m = MOTORS[i]
        return dm_motor.pack_mit(m.direction * good[0][i] + m.zero_offset_rad, 0.0, 20.0, 1.0, 0.0, m.limits)

    t_set = time.time()
    assert _wait(lambda: any(t > t_set and d == want(CMD_IDS[a]) for t, a, d in rig.monitor.frames[-50:]))
    bad = [a.copy() for a in good]
    if wrong_shape is None:
        bad[field][joint] = value
    else:
        bad[field] = np.zeros(wrong_shape)
    n0 = getattr(drv.state(), "rejected_commands", 0)
    t0 = time.time()
    try:
        accepted = drv.set_mit(*bad, source="test")
    except TypeError:  # a driver without the `source` argument
        accepted = drv.set_mit(*bad)
    assert _wait(lambda: len(rig.monitor.since(t0)) >= 4 * len(MOTORS))  # several servo cycles on the bus
    for _t, arb, data in rig.monitor.since(t0):
        assert data == want(CMD_IDS[arb])  # the last good command, bit for bit
    assert accepted is False and drv.state().rejected_commands == n0 + 1
    assert drv.state().mode == "mit" and not drv.state().fault


def _wait(pred, timeout_s: float = 20.0) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.005)
    return False


@pytest.fixture(scope="module")
def shared_rig(left_arm):
    rig = _Rig(left_arm, "nan")
    yield rig
    rig.close()
