"""Robot-side calibration poses: the Sharpa Wave fingertip positions that each calibration pose maps to.

For each pose in `CALIBRATION_POSES` the robot pose is the hand IK solution (mink, many ticks) for the
nominal synthetic human hand's fingertips scaled to the robot hand (ratio of flat middle-finger tip
distances from the wrist). Pinch poses are then refined: the thumb and the pinching finger are both sent to
the midpoint of their tips until the two fingertip sites meet (< 2 mm where reachable). The stored targets are the
*reached* fingertip positions, so every calibration target is reachable by construction, and a nominal
operator's calibration comes out close to a scaled identity.
"""

from __future__ import annotations

import functools

import numpy as np

from spd_retarget._errors import check_choice
from spd_retarget._hand_ik import HandIK, HandIKConfig
from spd_retarget._hand_model import HandKinematics
from spd_retarget._synthetic_hand import CALIBRATION_POSES, fingertips_of, pose_keypoints_palm
from spd_sim import joints

_SOLVE_TICKS = 150
_PINCH_ROUNDS = 4


def robot_hand_scale(side: str) -> float:
    """Robot / nominal human hand size: ratio of the flat middle-fingertip distances from the wrist."""
    robot_tip = HandKinematics(side).fingertips_m(np.zeros(joints.NUM_HAND_JOINTS))[2]
    human_tip = fingertips_of(pose_keypoints_palm("flat", side))[2]
    return float(np.linalg.norm(robot_tip) / np.linalg.norm(human_tip))


@functools.lru_cache(maxsize=4)
def robot_reference_poses(side: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """pose -> (hand joints (22,) [rad], fingertips (5, 3) [m] in the robot palm frame). Cached per side."""
    check_choice("side", side, joints.SIDES)
    scale = robot_hand_scale(side)
    ik = HandIK(side, HandIKConfig(method="mink", iterations=4, posture_cost=1e-4))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for pose in CALIBRATION_POSES:
        ik.reset(np.zeros(joints.NUM_HAND_JOINTS))
        target = fingertips_of(pose_keypoints_palm(pose, side)) * scale
        for _ in range(_SOLVE_TICKS):
            ik.solve(target)
        if pose.startswith("pinch_"):
            finger = 1 + ("index", "middle", "ring", "pinky").index(pose.removeprefix("pinch_"))
            for _ in range(_PINCH_ROUNDS):
                tips = ik.fingertips_m()
                target = tips.copy()
                target[0] = target[finger] = 0.5 * (tips[0] + tips[finger])
                for _ in range(_SOLVE_TICKS):
                    ik.solve(target)
        q = ik.q_hand_rad.copy()
        q.setflags(write=False)
        tips = ik.fingertips_m()
        tips.setflags(write=False)
        out[pose] = (q, tips)
    return out


def robot_reference_fingertips(side: str) -> dict[str, np.ndarray]:
    """pose -> fingertips (5, 3) [m] in the robot palm frame."""
    return {pose: tips for pose, (_, tips) in robot_reference_poses(side).items()}


@functools.lru_cache(maxsize=4)
def nominal_calibration(side: str):
    """The calibration of the nominal synthetic operator hand (no noise): the default before an operator calibrates."""
    from spd_retarget._hand_calibration import fit_calibration

    samples = {pose: fingertips_of(pose_keypoints_palm(pose, side))[None] for pose in CALIBRATION_POSES}
    return fit_calibration(
        samples,
        robot_reference_fingertips(side),
        side,
        operator="nominal",
        ridge_scale=robot_hand_scale(side),
    )
