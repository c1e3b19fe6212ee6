import numpy as np
import pytest

from spd_hw import _dm_motor as dm_motor
from spd_hw._dm_motor import MOTOR_MODELS, MotorStatus
from spd_hw._errors import UnknownNameError

L4340 = MOTOR_MODELS["DM4340"]


def test_motor_table_matches_the_dm_registers():
    assert (L4340.p_max_rad, L4340.v_max_rad_s, L4340.t_max_nm) == (12.5, 10.0, 28.0)
    l4310 = MOTOR_MODELS["DM4310"]
    assert (l4310.p_max_rad, l4310.v_max_rad_s, l4310.t_max_nm) == (12.5, 30.0, 10.0)


def test_yam_pro_motor_map_has_40_to_1_motors_on_j1_to_j4():
    assert [m.model for m in dm_motor.YAM_PRO_MOTORS] == ["DM4340"] * 4 + ["DM4310"] * 2
    assert [m.can_id for m in dm_motor.YAM_PRO_MOTORS] == [1, 2, 3, 4, 5, 6]
    assert dm_motor.YAM_PRO_MOTORS[0].reply_id == 0x11


def test_mit_packing_matches_the_reference_bit_layout():
    # Reference: the public DM C/Python drivers' nibble packing, computed by hand for known values.
    p, v, kp, kd, t = 0.0, 0.0, 250.0, 2.5, 0.0
    data = dm_motor.pack_mit(p, v, kp, kd, t, L4340)
    pu, vu, kpu, kdu, tu = 32767, 2047, 2047, 2047, 2047
    expected = bytes(
        [
            pu >> 8,
            pu & 0xFF,
            vu >> 4,
            ((vu & 0xF) << 4) | (kpu >> 8),
            kpu & 0xFF,
            kdu >> 4,
            ((kdu & 0xF) << 4) | (tu >> 8),
            tu & 0xFF,
        ]
    )
    assert data == expected
    top = dm_motor.pack_mit(12.5, 10.0, 500.0, 5.0, 28.0, L4340)
    assert top == bytes([0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
    bottom = dm_motor.pack_mit(-12.5, -10.0, 0.0, 0.0, -28.0, L4340)
    assert bottom == bytes(8)


def test_out_of_range_values_are_clamped_onto_the_range():
    assert dm_motor.pack_mit(99.0, -99.0, 1e4, -1.0, 1e3, L4340) == dm_motor.pack_mit(
        12.5, -10.0, 500.0, 0.0, 28.0, L4340
    )


def test_mit_round_trip_is_within_one_quantum():
    rng = np.random.default_rng(0)
    for _ in range(200):
        x = (
            rng.uniform(-12, 12),
            rng.uniform(-9, 9),
            rng.uniform(0, 500),
            rng.uniform(0, 5),
            rng.uniform(-27, 27),
        )
        y = dm_motor.unpack_mit(dm_motor.pack_mit(*x, L4340), L4340)
        quanta = (25 / 65535, 20 / 4095, 500 / 4095, 5 / 4095, 56 / 4095)
        assert all(abs(a - b) <= q for a, b, q in zip(x, y, quanta))


def test_reply_round_trip_keeps_state_id_and_temperatures():
    data = dm_motor.pack_reply(3, MotorStatus.OVER_CURRENT, 1.0, -2.0, 5.0, 41, 52, L4340)
    r = dm_motor.unpack_reply(data, L4340)
    assert (r.status, r.id_nibble, r.temp_mosfet_c, r.temp_rotor_c) == (0xA, 3, 41, 52)
    assert abs(r.p_rad - 1.0) < 1e-3 and abs(r.v_rad_s + 2.0) < 1e-2 and abs(r.tau_nm - 5.0) < 2e-2


def test_special_frames_are_ff_times_seven_plus_the_code():
    assert dm_motor.ENABLE.hex() == "fffffffffffffffc"
    assert (
        dm_motor.DISABLE[-1] == 0xFD and dm_motor.SAVE_ZERO[-1] == 0xFE and dm_motor.CLEAR_ERROR[-1] == 0xFB
    )


def test_status_codes_and_errors():
    assert MotorStatus(0xD).name == "LOST_COMMUNICATION"
    assert MotorStatus.OVERLOAD.is_error and not MotorStatus.OK.is_error and not MotorStatus.DISABLED.is_error


def test_multi_turn_unwrap_follows_a_continuous_angle_through_wraps():
    u = dm_motor.MultiTurnUnwrapper(12.5)
    truth = np.linspace(0, 60, 600)  # several wraps of the 25 rad window
    got = [u.update(dm_motor.wrap_position(q, 12.5)) for q in truth]
    np.testing.assert_allclose(got, truth, atol=1e-9)
    down = [u.update(dm_motor.wrap_position(q, 12.5)) for q in truth[::-1]]
    np.testing.assert_allclose(down, truth[::-1], atol=1e-9)


def test_unknown_motor_model_lists_the_known_ones():
    with pytest.raises(UnknownNameError, match="DM4310"):
        dm_motor.motor_limits("DM9999")
