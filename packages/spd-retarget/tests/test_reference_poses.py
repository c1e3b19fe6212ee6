import numpy as np

from spd_retarget._reference_poses import nominal_calibration, robot_reference_poses
from spd_retarget._synthetic_hand import CALIBRATION_POSES
from spd_sim import joints


def test_robot_pinch_poses_bring_thumb_and_finger_tips_together_within_limits():
    for side in joints.SIDES:
        poses = robot_reference_poses(side)
        assert tuple(poses) == CALIBRATION_POSES
        lo, hi = joints.JOINT_LIMITS_RAD[joints.hand_slice(side)].T
        for pose, (q, tips) in poses.items():
            assert np.all(q >= lo) and np.all(q <= hi)
            if pose.startswith("pinch_"):
                finger = 1 + ("index", "middle", "ring", "pinky").index(pose.removeprefix("pinch_"))
                assert np.linalg.norm(tips[0] - tips[finger]) < 2e-3


def test_left_and_right_reference_poses_are_mirror_images():
    left, right = robot_reference_poses("left"), robot_reference_poses("right")
    for pose in CALIBRATION_POSES:
        mirrored = right[pose][1] * np.array([1.0, -1.0, 1.0])
        assert np.abs(left[pose][1] - mirrored).max() < 2e-3


def test_nominal_calibration_fits_the_nominal_hand_within_a_centimetre():
    for side in joints.SIDES:
        assert np.all(nominal_calibration(side).residual_mm < 10.0)  # 7 poses, 12 unknowns per digit
