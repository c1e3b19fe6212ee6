import mujoco
import numpy as np
import pytest

from spd_sim import _robot as robot
from spd_sim import joints
from spd_sim._errors import InvalidInputError, SpdSimError


@pytest.fixture(scope="module")
def model():
    return robot.robot_model()


def test_joint_names_are_the_model_joint_and_actuator_order(model):
    assert len(joints.JOINT_NAMES) == joints.NUM_JOINTS == 56
    assert [model.actuator(i).name for i in range(model.nu)] == list(joints.JOINT_NAMES)
    for name in joints.JOINT_NAMES:
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0


def test_slices_partition_the_vector_in_documented_order():
    covered = np.zeros(56, dtype=int)
    for s in (joints.LEFT_ARM, joints.LEFT_HAND, joints.RIGHT_ARM, joints.RIGHT_HAND):
        covered[s] += 1
    assert (covered == 1).all()
    assert joints.JOINT_NAMES[joints.LEFT_HAND][0] == "left_thumb_CMC_FE"
    assert joints.JOINT_NAMES[joints.RIGHT_ARM][0] == "right_joint1"


def test_limit_table_matches_the_compiled_model(model):
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joints.JOINT_NAMES]
    np.testing.assert_allclose(model.jnt_range[ids], joints.JOINT_LIMITS_RAD, atol=1e-9)


def test_mirroring_twice_is_the_identity():
    q = np.random.default_rng(0).normal(size=(7, 56))
    np.testing.assert_array_equal(joints.mirror_joints(joints.mirror_joints(q)), q)


def test_mirror_signs_match_the_reflected_joint_axes(model):
    """A left joint's world axis a maps to the right joint's axis b = -(M a) (sign +1) or M a (sign -1),
    with M the reflection y -> -y (axes are pseudovectors)."""
    data = mujoco.MjData(model)
    data.qpos[robot.joint_qpos_adr(model)] = robot.home_qpos()
    mujoco.mj_forward(model, data)
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joints.JOINT_NAMES]
    M = np.diag([1.0, -1.0, 1.0])
    for i in range(joints.NUM_SIDE_JOINTS):
        a, b = data.xaxis[ids[i]], data.xaxis[ids[i + joints.NUM_SIDE_JOINTS]]
        expected = -(M @ a) * joints.MIRROR_SIGN[i + joints.NUM_SIDE_JOINTS]
        np.testing.assert_allclose(b, expected, atol=1e-6, err_msg=joints.JOINT_NAMES[i])


def test_mirrored_pose_puts_the_hands_at_mirrored_positions(model):
    """The YAM chain has small lateral link offsets; the mirror holds to within 2 mm for hand-held poses."""
    rng = np.random.default_rng(1)
    data = mujoco.MjData(model)
    adr = robot.joint_qpos_adr(model)
    for _ in range(5):
        q = joints.clip_to_limits(robot.home_qpos() + rng.uniform(-0.3, 0.3, 56))
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        tips = {s: np.array([data.site(n).xpos for n in robot.FINGERTIP_SITES[s]]) for s in joints.SIDES}
        data.qpos[adr] = joints.mirror_joints(q)
        mujoco.mj_kinematics(model, data)
        mirrored = {s: np.array([data.site(n).xpos for n in robot.FINGERTIP_SITES[s]]) for s in joints.SIDES}
        flip = np.array([1.0, -1.0, 1.0])
        np.testing.assert_allclose(mirrored["right"], tips["left"] * flip, atol=2e-3)
        np.testing.assert_allclose(mirrored["left"], tips["right"] * flip, atol=2e-3)


def test_mirror_rejects_wrong_width():
    with pytest.raises(InvalidInputError, match="56"):  # spd-sim's error, a ValueError
        joints.mirror_joints(np.zeros(55))
    joints.mirror_joints(np.zeros(56))


def test_unknown_side_names_the_valid_sides():
    with pytest.raises(InvalidInputError, match="left"):
        joints.arm_slice("middle")


def test_a_scene_step_refuses_a_command_of_the_wrong_shape_or_not_finite():
    from spd_sim._tasks import build_scene

    scene = build_scene("cups", seed=0)
    q = robot.home_qpos()
    scene.step(q)
    with pytest.raises(InvalidInputError, match=r"shape \(56,\)"):
        scene.step(q[:55])
    q[3] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        scene.step(q)
    assert issubclass(InvalidInputError, SpdSimError) and issubclass(InvalidInputError, ValueError)
