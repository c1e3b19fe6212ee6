import numpy as np
import pytest

from spd_retarget import InvalidInputError, UnknownChoiceError
from spd_retarget._hand_model import kinematic_hand_model
from spd_retarget._keypoints import (
    MANUS_KEYPOINTS,
    XRHAND_JOINTS,
    fingertips_in_palm,
    keypoints_in_palm,
    keypoints_valid,
    palm_frame,
)
from spd_retarget._quaternion import mat_from_wxyz, random_wxyz
from spd_retarget._synthetic_hand import palm_to_world, pose_keypoints_palm


def test_conventions_have_25_points_in_anatomical_order():
    assert len(XRHAND_JOINTS) == len(MANUS_KEYPOINTS) == 25
    assert (
        XRHAND_JOINTS[0] == "wrist"
        and XRHAND_JOINTS[4] == "thumb-tip"
        and XRHAND_JOINTS[24] == "pinky-finger-tip"
    )
    assert XRHAND_JOINTS[6] == "index-finger-phalanx-proximal"
    assert MANUS_KEYPOINTS[9] == "index_tip"


@pytest.mark.parametrize("side", ["left", "right"])
def test_palm_frame_is_independent_of_the_hand_pose_in_the_world(side):
    rng = np.random.default_rng(0)
    k_palm = pose_keypoints_palm("pinch_middle", side)
    for _ in range(5):
        R = mat_from_wxyz(random_wxyz(rng))
        k_world = palm_to_world(k_palm, rng.normal(size=3), R)
        assert np.allclose(keypoints_in_palm(k_world, side), k_palm, atol=1e-12)


def test_left_handed_centimetre_manus_input_gives_the_same_palm_points():
    k_palm = pose_keypoints_palm("fist", "right")
    k_rh = palm_to_world(
        k_palm,
        np.array([0.1, 0.2, 1.0]),
        mat_from_wxyz(np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2])),
    )
    k_lh_cm = k_rh * 100.0
    k_lh_cm[:, 2] *= -1.0  # the same physical points in a left-handed frame (z flipped), in centimetres
    assert np.allclose(keypoints_in_palm(k_lh_cm, "right", "manus_unreal"), k_palm, atol=1e-12)
    assert np.allclose(keypoints_in_palm(k_rh, "right", "manus"), k_palm, atol=1e-12)


def test_handedness_matters_a_right_hand_read_as_left_flips_the_palm_normal():
    k = pose_keypoints_palm("fist", "right")
    _, R_right = palm_frame(k, "right")
    _, R_left = palm_frame(k, "left")
    assert np.allclose(R_right[:, 0], -R_left[:, 0])  # volar axis
    # fingertips of a fist are on the volar side (+x) only when read with the right handedness
    assert np.all(fingertips_in_palm(k, "right")[1:, 0] > 0.0)
    assert np.all(fingertips_in_palm(k, "left")[1:, 0] < 0.0)


@pytest.mark.parametrize("side", ["left", "right"])
def test_robot_hand_geometry_gives_the_palm_frame_of_its_wrist_site(side):
    """The keypoint palm frame applied to the Sharpa Wave's own knuckles and wrist matches the wrist site."""
    m = kinematic_hand_model(side)
    import mujoco

    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    k = np.zeros((25, 3))
    k[6] = d.body(f"{side}_index_MCP_VL").xpos
    k[11] = d.body(f"{side}_middle_MCP_VL").xpos
    k[21] = d.body(f"{side}_pinky_MCP_VL").xpos
    _, R = palm_frame(k, side)
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    assert np.rad2deg(angle) < 15.0, np.rad2deg(angle)  # knuckles are not exactly on the site's axes


def test_invalid_keypoints_are_detected_and_bad_shapes_rejected():
    k = pose_keypoints_palm("flat")
    assert keypoints_valid(k)
    assert not keypoints_valid(None)
    bad = k.copy()
    bad[3, 1] = np.nan
    assert not keypoints_valid(bad)
    assert not keypoints_valid(np.zeros((25, 3)))
    with pytest.raises(InvalidInputError, match=r"\(25, 3\)"):
        keypoints_in_palm(np.zeros((21, 3)), "right")
    with pytest.raises(UnknownChoiceError, match="webxr"):
        keypoints_in_palm(k, "right", "openxr")
    with pytest.raises(UnknownChoiceError, match="left"):
        palm_frame(k, "middle")
