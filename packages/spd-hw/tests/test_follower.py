"""The follower's control law and the whole arm controller against the emulated arm (in-process)."""

import time

import can
import mujoco
import numpy as np
import pytest

from spd_hw import _dm_motor as dm_motor
from spd_hw._arm_model import ArmDynamics, arm_model, home_arm_q_rad
from spd_hw._arm_node import ArmController
from spd_hw._dm_driver import DmArmDriver
from spd_hw._emulator import DmMotorEmulator
from spd_hw._follower import ArmFollower, FollowerConfig
from spd_hw._messages import Safety
from spd_hw._watchdog import Watchdog, WatchdogConfig
from spd_sim import joints

MARGIN_S = 0.3
"""Allowed over each documented bound: thread scheduling on a loaded, shared 2-core box."""


@pytest.fixture(scope="module")
def left_arm():
    return arm_model("left")


def test_gravity_torque_matches_mj_inverse_at_rest(left_arm):
    dyn = ArmDynamics(left_arm)
    m = left_arm.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = home_arm_q_rad("left") + rng.uniform(-0.3, 0.3, 6)
        d.qpos[:] = 0
        d.qpos[left_arm.hand_qpos_adr] = dyn.data.qpos[left_arm.hand_qpos_adr]
        d.qpos[left_arm.arm_qpos_adr] = q
        d.qvel[:] = 0
        d.qacc[:] = 0
        mujoco.mj_inverse(m, d)
        # mj_inverse also subtracts passive forces; the arm has none at rest (no springs, no gravcomp).
        np.testing.assert_allclose(dyn.gravity_nm(q), d.qfrc_inverse[left_arm.arm_dof_adr], atol=1e-9)


def test_the_hand_payload_loads_the_shoulder(left_arm):
    # Without the hand (mass zeroed) the shoulder pitch torque is smaller: the payload is in the model.
    dyn = ArmDynamics(left_arm)
    q = home_arm_q_rad("left")
    with_hand = dyn.gravity_nm(q)
    m2 = arm_model("left").model
    for b in range(m2.nbody):
        if "hand" in m2.body(b).name or any(f in m2.body(b).name for f in joints.FINGERS):
            m2.body_mass[b] = 0.0
    d2 = ArmDynamics(type(left_arm)(**{**left_arm.__dict__, "model": m2}))
    without = d2.gravity_nm(q)
    assert abs(with_hand[2]) > abs(without[2]) + 1.0


def test_commands_respect_joint_velocity_and_torque_limits(left_arm):
    cfg = FollowerConfig()
    f = ArmFollower("left", ArmDynamics(left_arm), cfg)
    rng = np.random.default_rng(0)
    q = home_arm_q_rad("left")
    lim = joints.JOINT_LIMITS_RAD[joints.LEFT_ARM]
    prev_ref = None
    for _ in range(500):
        goal = rng.uniform(-10, 10, 6)  # wild, out-of-range leader commands
        dq = rng.uniform(-3, 3, 6)
        c = f.track(goal, q, dq)
        # Targets stay inside the limits, or between the limits and the measured pose (pulling inwards).
        assert np.all(c.p_rad >= np.minimum(lim[:, 0], q)) and np.all(c.p_rad <= np.maximum(lim[:, 1], q))
        assert np.all(f.q_ref >= lim[:, 0]) and np.all(f.q_ref <= lim[:, 1])
        assert np.all(np.abs(c.v_rad_s) <= np.array(cfg.max_speed_rad_s) + 1e-9)
        tau = c.kp * (c.p_rad - q) + c.kd * (c.v_rad_s - dq) + c.tau_nm
        assert np.all(np.abs(tau) <= np.array(cfg.max_tau_nm) + 1e-9)
        if prev_ref is not None:
            assert np.all(np.abs(f.q_ref - prev_ref) <= np.array(cfg.max_speed_rad_s) * f.dt_s + 1e-9)
        prev_ref = f.q_ref.copy()
        q = np.clip(q + rng.uniform(-0.05, 0.05, 6), lim[:, 0], lim[:, 1])


EMULATOR_WATCHDOG = WatchdogConfig(feedback_timeout_s=0.3)
"""For rigs that expect no fault: the emulator is a thread of this process, which a loaded 2-core box can
starve for 100+ ms (a real DM motor answers within the servo period). Fault tests pass the hardware default."""


class _Rig:
    def __init__(self, arm, name, watchdog=EMULATOR_WATCHDOG, follower=FollowerConfig()):
        ch = f"spd-test-{name}"
        self.emu = DmMotorEmulator(
            can.Bus(interface="virtual", channel=ch), dm_motor.YAM_PRO_MOTORS, arm
        ).start()
        self.drv = DmArmDriver(can.Bus(interface="virtual", channel=ch), dm_motor.YAM_PRO_MOTORS)
        self.ctl = ArmController(
            "left",
            self.drv,
            ArmFollower("left", ArmDynamics(arm), follower),
            Watchdog(joints.JOINT_LIMITS_RAD[joints.LEFT_ARM], watchdog),
        )
        self.ctl.start()
        self.states = []

    def run(self, seconds, goal_fn=None, hz=120.0):
        t0 = time.monotonic()
        while (t := time.monotonic() - t0) < seconds:
            if goal_fn is not None:
                goal = goal_fn(t)
                if goal is not None:
                    self.ctl.command(goal, time.monotonic_ns())
            self.states.append((time.monotonic_ns(), self.ctl.tick()))
            time.sleep(1.0 / hz)

    def close(self):
        self.drv.close()
        self.emu.stop()
        self.drv.bus.shutdown(), self.emu.bus.shutdown()


def _first(states, pred):
    return next((t for t, s in states if pred(s)), None)


def test_arm_tracks_a_moving_target_with_gravity_compensation(left_arm):
    rig = _Rig(left_arm, "track")
    home = home_arm_q_rad("left")
    goal = lambda t: home + 0.15 * np.sin(2 * np.pi * 0.4 * t) * np.array([1, 1, 1, 1, 1, 1.0])  # noqa: E731
    try:
        rig.run(3.0, goal)
        errs = np.array([s.q_rad - s.q_target_rad for _, s in rig.states[-120:]])
        assert all(int(s.safety) == Safety.ACTIVE for _, s in rig.states[5:])
        assert np.sqrt(np.mean(errs**2)) < 0.05  # rad RMS over the last second
    finally:
        rig.close()


def test_the_command_on_the_bus_stays_inside_the_joint_limits_when_the_leaders_goal_is_far_outside(left_arm):
    """The follower is the one joint-limit clip between the leader and CAN: goals 2 rad past every upper
    limit reach the bus as MIT positions inside the limits (decoded from the frames themselves)."""
    rig = _Rig(left_arm, "bus_limits")
    sniffer = can.Bus(interface="virtual", channel="spd-test-bus_limits")
    lim = joints.JOINT_LIMITS_RAD[joints.LEFT_ARM]
    motors = {m.can_id: m for m in dm_motor.YAM_PRO_MOTORS}
    try:
        for _ in range(300):  # by ticks, not time: the reference moves max_speed_rad_s / 120 Hz a tick
            rig.ctl.command(lim[:, 1] + 2.0, time.monotonic_ns())
            rig.ctl.tick()
            time.sleep(1 / 120)
        p_joint = []
        while (msg := sniffer.recv(0)) is not None:
            m = motors.get(msg.arbitration_id)
            if (
                m is None or len(msg.data) != 8 or bytes(msg.data[:7]) == b"\xff" * 7
            ):  # replies, enable/disable
                continue
            p_motor = dm_motor.unpack_mit(bytes(msg.data), m.limits)[0]
            p_joint.append((m.can_id, m.direction * (p_motor - m.zero_offset_rad)))
    finally:
        sniffer.shutdown()
        rig.close()
    assert len(p_joint) > 100
    quantum = 25.0 / 0xFFFF  # 16-bit MIT position over +-12.5 rad
    for i, m in enumerate(dm_motor.YAM_PRO_MOTORS):
        ps = np.array([p for cid, p in p_joint if cid == m.can_id])
        assert np.all(ps >= lim[i, 0] - quantum) and np.all(ps <= lim[i, 1] + quantum), m.joint
    # The goal was clipped, not ignored: the reference went to the (margin-shrunk) upper limits.
    np.testing.assert_allclose(rig.ctl.follower.q_ref, rig.ctl.follower.hi, atol=1e-9)


def test_without_gravity_compensation_the_arm_sags_more(left_arm):
    home = home_arm_q_rad("left")
    out = {}
    for gc in (True, False):
        rig = _Rig(left_arm, f"sag{gc}", follower=FollowerConfig(gravity_comp=gc))
        try:
            rig.run(1.5, lambda t: home)
            out[gc] = np.abs(rig.states[-1][1].q_rad - home).max()
        finally:
            rig.close()
    assert out[True] < 0.03 and out[False] > 2 * out[True]


def test_stale_command_damps_then_turns_torque_off_within_the_bound(left_arm):
    wd = WatchdogConfig()
    rig = _Rig(left_arm, "stale", watchdog=wd)
    home = home_arm_q_rad("left")
    try:
        rig.run(2.0, lambda t: home if t < 0.5 else None)  # leader stops at 0.5 s
        last_cmd = rig.ctl.last_command_ns
        t_damped = _first(rig.states, lambda s: int(s.safety) == Safety.DAMPED)
        t_off = _first(rig.states, lambda s: int(s.safety) == Safety.OFF)
        assert t_damped is not None and t_off is not None
        # Documented: damped within command_timeout + 1 follower period; generous margin for a loaded box.
        assert (t_damped - last_cmd) / 1e9 <= wd.command_timeout_s + 1 / 120 + MARGIN_S
        assert (t_off - t_damped) / 1e9 <= wd.damped_hold_s + 1 / 120 + MARGIN_S
        assert rig.ctl.watchdog.fault == "stale_command"
        assert _until_status(rig.drv, dm_motor.MotorStatus.DISABLED)
    finally:
        rig.close()


def _until_status(drv, status, timeout_s=2.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if np.all(drv.state().status == status):
            return True
        time.sleep(0.01)
    return False


def test_lost_feedback_puts_the_arm_in_the_safe_state(left_arm):
    wd = WatchdogConfig()
    rig = _Rig(left_arm, "feedback", watchdog=wd)
    home = home_arm_q_rad("left")
    try:
        rig.run(0.5, lambda t: home)
        t_drop = time.monotonic_ns()
        rig.emu.drop_feedback = True
        rig.run(0.5, lambda t: home)
        t_damped = _first(rig.states, lambda s: int(s.safety) == Safety.DAMPED)
        assert rig.ctl.watchdog.fault == "lost_feedback"
        assert (t_damped - t_drop) / 1e9 <= wd.feedback_timeout_s + 1 / 120 + MARGIN_S
    finally:
        rig.close()


def test_a_motor_error_puts_the_arm_in_the_safe_state_and_reset_recovers(left_arm):
    rig = _Rig(left_arm, "error")
    home = home_arm_q_rad("left")
    try:
        rig.run(0.5, lambda t: home)
        t_err = time.monotonic_ns()
        rig.emu.inject_error(1, dm_motor.MotorStatus.OVER_CURRENT)
        rig.run(0.3, lambda t: home)
        t_damped = _first(rig.states, lambda s: int(s.safety) == Safety.DAMPED)
        assert rig.ctl.watchdog.fault == "motor_error"
        assert "joint2=OVER_CURRENT" in rig.ctl.watchdog.events[0].detail
        assert (t_damped - t_err) / 1e9 <= 1 / 250 + 1 / 120 + MARGIN_S
        rig.ctl.reset()
        rig.run(0.5, lambda t: home)
        assert int(rig.states[-1][1].safety) == Safety.ACTIVE
    finally:
        rig.close()


def _snapshot(q, dq=None, status=None, temps=None, unanswered=None, now=10**12):
    from spd_hw._dm_driver import DriverState

    n = 6
    return DriverState(
        q_rad=q,
        dq_rad_s=np.zeros(n) if dq is None else dq,
        tau_nm=np.zeros(n),
        status=np.ones(n, np.uint8) if status is None else status,
        temp_mosfet_c=np.full(n, 40.0),
        temp_rotor_c=np.full(n, 40.0) if temps is None else temps,
        last_reply_ns=np.full(n, now),
        unanswered=np.zeros(n, np.int64) if unanswered is None else unanswered,
        last_cycle_ns=now,
        replies=1,
        commands_sent=1,
        garbage_frames=0,
        foreign_frames=0,
        tx_errors=0,
        mode="mit",
    )


def test_an_out_of_range_reading_trips_the_watchdog():
    lim = joints.JOINT_LIMITS_RAD[joints.LEFT_ARM]
    wd = Watchdog(lim)
    now = 10**12
    home = home_arm_q_rad("left")
    assert wd.check(now, now, _snapshot(home)) == "none"
    q = home.copy()
    q[1] = lim[1, 1] + 0.5
    assert wd.check(now, now, _snapshot(q)) == "out_of_range"
    assert wd.check(now, now, _snapshot(home, dq=np.full(6, 20.0))) == "out_of_range"
    assert wd.check(now, now, _snapshot(home, temps=np.full(6, 120.0))) == "out_of_range"
    wd.update(now, "out_of_range")
    assert wd.safety == Safety.DAMPED
    wd.update(now + int(0.6e9), "none")
    assert wd.safety == Safety.OFF


def test_lost_feedback_is_a_reply_older_than_the_timeout_with_unanswered_commands():
    cfg = WatchdogConfig()
    assert (cfg.feedback_timeout_s, cfg.feedback_min_unanswered) == (0.1, 3)  # documented in the README
    wd = Watchdog(joints.JOINT_LIMITS_RAD[joints.LEFT_ARM])
    now = 10**12
    home = home_arm_q_rad("left")
    # A host stall (nothing sent, so nothing unanswered) is not lost feedback ...
    assert wd.check(now, now, _snapshot(home, now=now - int(0.3e9))) == "none"

    def snap(age_ms: float, unanswered: int):
        s = _snapshot(home, unanswered=np.array([0, 0, unanswered, 0, 0, 0]), now=now)
        s.last_reply_ns = np.array([now, now, now - int(age_ms * 1e6), now, now, now])
        s.last_cycle_ns = now
        return s

    # ... just below / above the timeout and the unanswered minimum (fake clock: no wall time involved),
    assert wd.check(now, now, snap(99.9, 3)) == "none"
    assert wd.check(now, now, snap(100.1, 2)) == "none"
    assert wd.check(now, now, snap(100.1, 3)) == "lost_feedback" and "joints [3]" in wd.fault_detail
    # and whatever rate the servo loop runs at: 3 commands in 100 ms is a 30 Hz loop.
    stalled = _snapshot(home, unanswered=np.array([0, 0, 26, 0, 0, 0]), now=now - int(0.2e9))
    stalled.last_cycle_ns = now
    assert wd.check(now, now, stalled) == "lost_feedback"
    assert wd.check(now + int(0.6e9), now + int(0.6e9), _snapshot(home)) == "lost_feedback"
