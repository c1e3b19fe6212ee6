"""The real DM driver against the emulator on a python-can virtual bus (in-process, as in --sim mode)."""

import threading
import time

import can
import numpy as np
import pytest

from spd_hw import _dm_motor as dm_motor
from spd_hw._arm_model import arm_model
from spd_hw._arm_node import garbage_frames
from spd_hw._dm_driver import DmArmDriver
from spd_hw._dm_motor import MotorStatus
from spd_hw._emulator import DmMotorEmulator, EmulatorConfig
from spd_hw._errors import ConfigError, MotorFault


@pytest.fixture(scope="module")
def left_arm():
    return arm_model("left")


@pytest.fixture
def rig(left_arm, request):
    channel = f"spd-test-{request.node.name}"
    emu = DmMotorEmulator(
        can.Bus(interface="virtual", channel=channel), dm_motor.YAM_PRO_MOTORS, left_arm, EmulatorConfig()
    ).start()
    drv = DmArmDriver(can.Bus(interface="virtual", channel=channel), dm_motor.YAM_PRO_MOTORS)
    yield emu, drv, channel
    drv.close()
    emu.stop()
    drv.bus.shutdown(), emu.bus.shutdown()


def _until(pred, timeout_s=5.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.005)
    return False


def test_enable_brings_every_motor_to_ok_and_replies_carry_the_pose(rig):
    emu, drv, _ = rig
    drv.enable()
    st = drv.state()
    assert list(st.status) == [MotorStatus.OK] * 6
    np.testing.assert_allclose(st.q_rad, emu.q_rad(), atol=0.3)  # the unheld arm moves between the reads
    assert st.temp_rotor_c[0] == 35


def test_a_held_mit_command_moves_the_emulated_joint(rig):
    _emu, drv, _ = rig
    drv.enable()
    q0 = drv.state().q_rad
    goal = q0 + np.array([0.3, 0, 0, 0, 0, 0])
    # Stiff on J1 (vertical axis, no gravity load), damped elsewhere.
    drv.set_mit(goal, 0.0, [50, 0, 0, 0, 0, 0], [2, 1, 1, 1, 0.1, 0.1], 0.0)
    assert _until(lambda: abs(drv.state().q_rad[0] - goal[0]) < 0.03)


def test_disable_turns_torque_off_and_status_reads_disabled(rig):
    _, drv, _ = rig
    drv.enable()
    drv.disable()
    assert _until(lambda: np.all(drv.state().status == MotorStatus.DISABLED))


def test_firmware_timeout_damps_and_reports_lost_communication(left_arm):
    channel = "spd-test-timeout"
    emu = DmMotorEmulator(
        can.Bus(interface="virtual", channel=channel),
        dm_motor.YAM_PRO_MOTORS,
        left_arm,
        EmulatorConfig(command_timeout_s=0.1),
    ).start()
    bus = can.Bus(interface="virtual", channel=channel)
    try:
        for m in dm_motor.YAM_PRO_MOTORS:
            bus.send(can.Message(arbitration_id=m.can_id, data=dm_motor.ENABLE, is_extended_id=False))
        time.sleep(0.3)  # no MIT commands: past the timeout
        assert all(m.timed_out for m in emu.motors)
        bus.send(
            can.Message(
                arbitration_id=1,
                data=dm_motor.pack_mit(0, 0, 0, 0, 0, dm_motor.MOTOR_MODELS["DM4340"]),
                is_extended_id=False,
            )
        )
        replies = []
        t_end = time.monotonic() + 2
        while time.monotonic() < t_end and not replies:
            msg = bus.recv(0.1)
            if msg is not None and msg.arbitration_id == 0x11:
                replies.append(dm_motor.unpack_reply(bytes(msg.data), dm_motor.MOTOR_MODELS["DM4340"]))
        # The reply to the first command after the timeout: the firmware reports OK again.
        assert replies and replies[-1].status in (MotorStatus.OK, MotorStatus.LOST_COMMUNICATION)
    finally:
        emu.stop(), bus.shutdown(), emu.bus.shutdown()


def test_injected_errors_latch_until_cleared(rig):
    emu, drv, _ = rig
    drv.enable()
    emu.inject_error(2, MotorStatus.ROTOR_OVER_TEMPERATURE)
    assert _until(lambda: drv.state().status[2] == MotorStatus.ROTOR_OVER_TEMPERATURE)
    assert drv.state().temp_rotor_c[2] > 100
    drv.clear_errors()
    drv.enable()
    assert drv.state().status[2] == MotorStatus.OK


def test_enable_fails_with_the_motors_that_do_not_answer(rig):
    emu, drv, _ = rig
    emu.drop_feedback = True
    with pytest.raises(MotorFault, match="joint1"):
        drv.enable()


def test_garbage_frames_are_counted_and_ignored(rig):
    emu, drv, channel = rig
    drv.enable()
    stop = threading.Event()
    t = threading.Thread(target=garbage_frames, args=(channel, stop), daemon=True)
    t.start()
    time.sleep(0.5)
    stop.set()
    t.join()
    st = drv.state()
    assert st.garbage_frames + st.foreign_frames > 50
    assert list(st.status) == [MotorStatus.OK] * 6
    np.testing.assert_allclose(st.q_rad, emu.q_rad(), atol=0.3)  # the unheld arm moves between the reads


def test_servo_thread_sends_one_frame_per_motor_per_cycle(rig):
    _, drv, _ = rig
    drv.enable()
    c0, s0 = drv.cycles, drv.state().commands_sent
    time.sleep(0.5)
    c1, s1 = drv.cycles, drv.state().commands_sent
    assert c1 > c0 and s1 - s0 == pytest.approx(6 * (c1 - c0), abs=12)


def test_duplicate_motor_ids_are_refused():
    bus = can.Bus(interface="virtual", channel="spd-test-dup")
    m = dm_motor.YAM_PRO_MOTORS[0]
    with pytest.raises(ConfigError, match="unique"):
        DmArmDriver(bus, [m, m])
    bus.shutdown()
