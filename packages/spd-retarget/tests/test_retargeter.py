import numpy as np
import pytest

from spd_retarget import HandInput, InvalidInputError, Retargeter, SyntheticOperator, UnknownChoiceError
from spd_retarget._retargeter import RetargeterConfig
from spd_sim import home_qpos, joints


@pytest.fixture(scope="module")
def retargeter():
    return Retargeter()


def _inputs(op, t):
    return {
        s: HandInput(v.wrist_position_m, v.wrist_quat_xyzw, v.keypoints_m) for s, v in op.sample(t).items()
    }


def test_tick_returns_56_finite_joint_targets_within_limits_and_timings(retargeter):
    retargeter.reset(home_qpos())
    op = SyntheticOperator()
    for i in range(120):
        out = retargeter.tick(_inputs(op, i / 60), True)
        assert out.q_rad.shape == (joints.NUM_JOINTS,)
        assert np.all(np.isfinite(out.q_rad))
        assert np.all(out.q_rad >= joints.JOINT_LIMITS_RAD[:, 0]) and np.all(
            out.q_rad <= joints.JOINT_LIMITS_RAD[:, 1]
        )
    assert not out.status.tracking_lost
    assert set(out.status.timings_ms) == {"wrist_ik_ms", "hand_ik_ms", "total_ms"}
    assert out.status.clutch_engaged == {"left": True, "right": True}


def test_nan_or_missing_keypoints_hold_the_last_hand_command_and_are_reported(retargeter):
    retargeter.reset(home_qpos())
    op = SyntheticOperator()
    for i in range(30):
        out = retargeter.tick(_inputs(op, i / 60), True)
    held = out.q_rad.copy()
    inputs = _inputs(op, 0.6)
    k = inputs["right"].keypoints_m.copy()
    k[9] = np.nan
    inputs["right"] = HandInput(inputs["right"].wrist_position_m, inputs["right"].wrist_quat_xyzw, k)
    inputs["left"] = HandInput(inputs["left"].wrist_position_m, inputs["left"].wrist_quat_xyzw, None)
    out = retargeter.tick(inputs, True)
    assert out.status.hand_tracking_lost == {"left": True, "right": True}
    assert np.array_equal(out.q_rad[joints.RIGHT_HAND], held[joints.RIGHT_HAND])
    assert np.array_equal(out.q_rad[joints.LEFT_HAND], held[joints.LEFT_HAND])
    assert np.all(np.isfinite(out.q_rad))


def test_lost_wrist_holds_the_arm_target_and_is_reported(retargeter):
    retargeter.reset(home_qpos())
    op = SyntheticOperator()
    for i in range(20):
        out = retargeter.tick(_inputs(op, i / 60), True)
    held = retargeter.clutches["left"].target[0]
    inputs = _inputs(op, 20 / 60)
    inputs["left"] = HandInput(
        np.array([np.nan, 0, 0]), inputs["left"].wrist_quat_xyzw, inputs["left"].keypoints_m
    )
    out = retargeter.tick(inputs, True)
    assert out.status.wrist_tracking_lost["left"] and not out.status.wrist_tracking_lost["right"]
    assert np.array_equal(
        retargeter.clutches["left"].target[0], held
    )  # raw target held; smoothing settles on it
    out = retargeter.tick({"right": inputs["right"]}, True)  # left side absent altogether
    assert out.status.wrist_tracking_lost["left"] and out.status.hand_tracking_lost["left"]


def test_clutch_cycles_never_jump_the_wrist_target(retargeter):
    retargeter.reset(home_qpos())
    op = SyntheticOperator()
    pedal = [False] * 10 + [True] * 60 + [False] * 40 + [True] * 60
    prev = None
    for i, engaged in enumerate(pedal):
        out = retargeter.tick(_inputs(op, i / 60), engaged)
        p = {s: out.status.wrist_targets[s][0] for s in joints.SIDES}
        if prev is not None:
            for s in joints.SIDES:
                assert np.linalg.norm(p[s] - prev[s]) < 0.01  # the synthetic wrist moves < 1 cm per tick
        prev = p


def test_engaging_does_not_move_the_robot(retargeter):
    q0 = home_qpos()
    retargeter.reset(q0)
    op = SyntheticOperator()
    out = retargeter.tick(_inputs(op, 3.0), True)  # first engaged tick: anchors, target unchanged
    for s in joints.SIDES:
        assert np.allclose(out.q_rad[joints.arm_slice(s)], q0[joints.arm_slice(s)], atol=1e-4)


def test_bad_inputs_raise_named_errors(retargeter):
    with pytest.raises(UnknownChoiceError, match="left, right"):
        retargeter.tick({"middle": None}, True)
    with pytest.raises(InvalidInputError, match="x-y-z-w"):
        retargeter.tick({"left": HandInput(np.zeros(3), np.zeros(3))}, True)
    with pytest.raises(InvalidInputError, match=r"\(25, 3\)"):
        retargeter.tick({"left": HandInput(None, None, np.zeros((21, 3)))}, True)
    with pytest.raises(UnknownChoiceError, match="webxr"):
        Retargeter(RetargeterConfig(keypoint_convention="leap"))


def test_an_operator_pinch_makes_the_robot_thumb_and_finger_meet(retargeter):
    """End to end through palm frame, nominal calibration and hand IK: each pinch closes to < 5 mm."""
    from spd_retarget._hand_model import HandKinematics
    from spd_retarget._synthetic_hand import palm_to_world, pose_keypoints_palm

    retargeter.reset(home_qpos())
    for side in joints.SIDES:
        fk = HandKinematics(side)
        for f, finger in enumerate(("index", "middle", "ring", "pinky"), start=1):
            k = palm_to_world(
                pose_keypoints_palm(f"pinch_{finger}", side), np.array([0.2, 1.1, -0.3]), np.eye(3)
            )
            for _ in range(30):
                out = retargeter.tick({side: HandInput(None, None, k)}, False)
            tips = fk.fingertips_m(out.q_rad[joints.hand_slice(side)])
            assert np.linalg.norm(tips[0] - tips[f]) < 5e-3, (side, finger)
