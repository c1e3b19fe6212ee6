"""`FollowerActuation`: a scene's arms through the follower and the DM motor model.

Pinned (README "Sim scenes on the real control path"): a 0.3 rad step settles within
`SETTLED_ERROR_RAD` (0.015 rad) 1 s after the command, with the follower and with the position servos; the
follower's reference speed limit keeps the error above 0.3 - 2 rad/s x t early on; the torque each motor
applies stays within its model's T_MAX (28 Nm DM4340, 10 Nm DM4310) and reaches it when the follower's
budget is set above it; the wire round trip equals the scalar frame codec bit for bit.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import spd_sim
from spd_hw import YAM_PRO_MOTORS, ConfigError, FollowerActuation, FollowerConfig
from spd_hw import _dm_motor as dm_motor
from spd_hw._follower_actuation import FollowerActuationConfig
from spd_sim import SceneConfig, joints
from spd_sim.rates import CONTROL_HZ

SCENE = "mugs"
ARM_IDX = np.r_[np.arange(0, 6), np.arange(28, 34)]
STEP_RAD = {"left_joint2": 0.3, "left_joint4": -0.3, "right_joint1": 0.2, "right_joint5": 0.3}
SETTLED_ERROR_RAD = 0.015
"""Max |q - command| over the 12 arm joints 1 s after a 0.3 rad step (measured: servos 0.008, follower 0.011)."""
T_MAX_NM = np.array([m.limits.t_max_nm for m in YAM_PRO_MOTORS] * 2)


def _scene(actuation=None):
    return spd_sim.build_scene(SCENE, 0, config=SceneConfig(actuation=actuation))


@pytest.fixture(scope="module")
def follower_scene():
    return _scene(FollowerActuation.factory())


def _step_errors(scene, ticks: int) -> tuple[np.ndarray, np.ndarray]:
    """Hold the start pose 0.25 s, then command the step: (max arm error per tick, final command)."""
    q0 = scene.qpos_robot
    cmd = q0.copy()
    for name, d in STEP_RAD.items():
        cmd[joints.JOINT_NAMES.index(name)] += d
    for _ in range(CONTROL_HZ // 4):
        scene.step(q0)
    errs = []
    for _ in range(ticks):
        scene.step(cmd)
        errs.append(np.abs(scene.qpos_robot - cmd)[ARM_IDX].max())
    return np.array(errs), cmd


def test_a_step_command_settles_within_the_bound_with_the_follower_as_with_the_position_servos(
    follower_scene,
):
    follower_scene.reset()
    servo = _scene(None)
    err_f, _ = _step_errors(follower_scene, CONTROL_HZ)
    err_s, _ = _step_errors(servo, CONTROL_HZ)
    print(
        f"error 1 s after a 0.3 rad step: follower {err_f[-1]:.4f} rad, position servos {err_s[-1]:.4f} rad"
    )
    assert err_f[-1] < SETTLED_ERROR_RAD and err_s[-1] < SETTLED_ERROR_RAD
    # The follower's reference moves at <= 2 rad/s (J1-J3): 3 ticks (50 ms) in, J2 is >= 0.3 - 0.1 rad away.
    vmax = FollowerConfig().max_speed_rad_s[1]
    assert err_f[2] > 0.3 - vmax * 3 / CONTROL_HZ
    # Without a held hand the arm carries its own weight: it does not sag while it holds.
    follower_scene.reset()
    q0 = follower_scene.qpos_robot
    for _ in range(CONTROL_HZ):
        follower_scene.step(q0)
    assert np.abs(follower_scene.qpos_robot - q0)[ARM_IDX].max() < 0.005


def test_quantization_through_the_frames_changes_tracking_by_under_a_milliradian():
    exact = _scene(FollowerActuation.factory(FollowerActuationConfig(quantize=False)))
    wire = _scene(FollowerActuation.factory())
    err_e, _ = _step_errors(exact, CONTROL_HZ)
    err_w, _ = _step_errors(wire, CONTROL_HZ)
    assert abs(err_e[-1] - err_w[-1]) < 1e-3
    assert not np.array_equal(exact.qpos_robot, wire.qpos_robot)  # it does change the motion


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    goal=st.lists(st.floats(-6.0, 6.0), min_size=12, max_size=12),
    ticks=st.integers(1, 12),
)
def test_every_applied_torque_is_within_its_motor_limit(follower_scene, goal, ticks):
    scene = follower_scene
    scene.reset()
    cmd = scene.qpos_robot
    cmd[ARM_IDX] = goal  # far past the joint limits too: the scene clips, the follower shrinks and limits
    act = scene.actuation
    for _ in range(ticks * 8):
        scene.step(cmd, substeps=1)
        assert np.all(np.abs(act.torque_nm) <= T_MAX_NM)
        assert np.array_equal(scene.data.ctrl[spd_sim.actuator_ids(scene.model)[ARM_IDX]], act.torque_nm)
        assert np.all(
            np.abs(scene.data.actuator_force[spd_sim.actuator_ids(scene.model)[ARM_IDX]]) <= T_MAX_NM
        )


def test_the_motor_clamp_binds_at_t_max_when_the_follower_budget_exceeds_it():
    big = FollowerConfig(max_tau_nm=(60.0,) * 6, kp_nm_per_rad=(400.0,) * 6, max_speed_rad_s=(50.0,) * 6)
    scene = _scene(FollowerActuation.factory(FollowerActuationConfig(follower=big)))
    cmd = scene.qpos_robot
    cmd[ARM_IDX] = joints.JOINT_LIMITS_RAD[ARM_IDX, 1]
    peak = np.zeros(12)
    for _ in range(16):
        scene.step(cmd, substeps=1)
        peak = np.maximum(peak, np.abs(scene.actuation.torque_nm))
    assert np.all(peak <= T_MAX_NM)
    assert np.any(peak == T_MAX_NM)  # saturated: the 28 / 10 Nm clamp is what held it


def test_a_run_is_deterministic():
    a, b = _scene(FollowerActuation.factory()), _scene(FollowerActuation.factory())
    _step_errors(a, 10)
    _step_errors(b, 10)
    assert np.array_equal(a.get_state(), b.get_state())


@settings(max_examples=60, deadline=None)
@given(
    cmd=st.lists(st.floats(-40.0, 40.0, allow_nan=False), min_size=5, max_size=5),
    pv=st.lists(st.floats(-40.0, 40.0, allow_nan=False), min_size=2, max_size=2),
    motor=st.sampled_from(YAM_PRO_MOTORS),
)
def test_the_wire_round_trip_equals_the_scalar_frames_bit_for_bit(cmd, pv, motor):
    lim = motor.limits
    wire = dm_motor.WireRoundTrip([lim])
    got = wire.command(np.array([cmd]))[0]
    want = dm_motor.unpack_mit(dm_motor.pack_mit(*cmd, lim), lim)
    assert got.tolist() == list(want)
    p, v = wire.reply(np.array([pv[0]]), np.array([pv[1]]))
    r = dm_motor.unpack_reply(dm_motor.pack_reply(motor.can_id, 1, pv[0], pv[1], 0.0, 35, 35, lim), lim)
    assert (float(p[0]), float(v[0])) == (r.p_rad, r.v_rad_s)


def test_follower_rate_and_scene_timestep_errors_name_the_valid_choices():
    with pytest.raises(ConfigError, match="must divide the 480 Hz"):
        FollowerActuationConfig(follower=FollowerConfig(rate_hz=100.0))
    with pytest.raises(ConfigError, match="servo_hz"):
        FollowerActuationConfig(servo_hz=0.0)
    scene = _scene(None)
    scene.model.opt.timestep = 0.001
    with pytest.raises(ConfigError, match="480 Hz physics step"):
        FollowerActuation(scene)


def test_factory_builds_with_its_config():
    cfg = dataclasses.replace(FollowerActuationConfig(), quantize=False)
    scene = _scene(FollowerActuation.factory(cfg))
    assert isinstance(scene.actuation, FollowerActuation) and scene.actuation.config is cfg
    assert isinstance(scene.actuation, spd_sim.Actuation)
