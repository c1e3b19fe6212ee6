"""spd_retarget: operator wrists and hands -> the 56 robot joint targets (mink IK). See README.md.

The package API is what this module re-exports. The 60 Hz entry point is `Retargeter.tick`.
"""

from spd_retarget._calibration_routine import MAX_FIT_RESIDUAL_MM as MAX_FIT_RESIDUAL_MM
from spd_retarget._calibration_routine import POSE_PROMPTS as POSE_PROMPTS
from spd_retarget._calibration_routine import CalibrationResult as CalibrationResult
from spd_retarget._calibration_routine import CalibrationRoutine as CalibrationRoutine
from spd_retarget._calibration_routine import CalibrationRoutineConfig as CalibrationRoutineConfig
from spd_retarget._clutch import R_WORLD_WEBXR as R_WORLD_WEBXR
from spd_retarget._clutch import ClutchConfig as ClutchConfig
from spd_retarget._clutch import WristClutch as WristClutch
from spd_retarget._diff_ik import BoxLimits as BoxLimits
from spd_retarget._diff_ik import DiffIK as DiffIK
from spd_retarget._diff_ik import installed_qp_solvers as installed_qp_solvers
from spd_retarget._errors import CalibrationError as CalibrationError
from spd_retarget._errors import CalibrationFileError as CalibrationFileError
from spd_retarget._errors import InvalidInputError as InvalidInputError
from spd_retarget._errors import MissingDependencyError as MissingDependencyError
from spd_retarget._errors import SolverError as SolverError
from spd_retarget._errors import SpdRetargetError as SpdRetargetError
from spd_retarget._errors import UnknownChoiceError as UnknownChoiceError
from spd_retarget._fingertip_task import FingertipPositionsTask as FingertipPositionsTask
from spd_retarget._hand_calibration import CALIBRATION_FORMAT as CALIBRATION_FORMAT
from spd_retarget._hand_calibration import CALIBRATION_VERSION as CALIBRATION_VERSION
from spd_retarget._hand_calibration import CalibrationRecorder as CalibrationRecorder
from spd_retarget._hand_calibration import HandCalibration as HandCalibration
from spd_retarget._hand_calibration import calibration_path as calibration_path
from spd_retarget._hand_calibration import (
    calibration_samples_from_keypoints as calibration_samples_from_keypoints,
)
from spd_retarget._hand_calibration import fit_calibration as fit_calibration
from spd_retarget._hand_calibration import load_calibration as load_calibration
from spd_retarget._hand_calibration import save_calibration as save_calibration
from spd_retarget._hand_ik import HAND_IK_METHODS as HAND_IK_METHODS
from spd_retarget._hand_ik import HandIK as HandIK
from spd_retarget._hand_ik import HandIKConfig as HandIKConfig
from spd_retarget._hand_model import HandKinematics as HandKinematics
from spd_retarget._hand_model import MocapHandConfig as MocapHandConfig
from spd_retarget._hand_model import kinematic_hand_model as kinematic_hand_model
from spd_retarget._hand_model import mocap_hand_model as mocap_hand_model
from spd_retarget._keypoints import FINGERTIP_KEYPOINTS as FINGERTIP_KEYPOINTS
from spd_retarget._keypoints import KEYPOINT_CONVENTIONS as KEYPOINT_CONVENTIONS
from spd_retarget._keypoints import MANUS_KEYPOINTS as MANUS_KEYPOINTS
from spd_retarget._keypoints import XRHAND_JOINTS as XRHAND_JOINTS
from spd_retarget._keypoints import KeypointConvention as KeypointConvention
from spd_retarget._keypoints import fingertips_in_palm as fingertips_in_palm
from spd_retarget._keypoints import keypoints_in_palm as keypoints_in_palm
from spd_retarget._keypoints import keypoints_valid as keypoints_valid
from spd_retarget._keypoints import palm_frame as palm_frame
from spd_retarget._operator_calibration import NOMINAL_OPERATOR as NOMINAL_OPERATOR
from spd_retarget._operator_calibration import OPERATOR_CALIBRATION_FORMAT as OPERATOR_CALIBRATION_FORMAT
from spd_retarget._operator_calibration import OPERATOR_CALIBRATION_VERSION as OPERATOR_CALIBRATION_VERSION
from spd_retarget._operator_calibration import OPERATORS_DIR_ENV as OPERATORS_DIR_ENV
from spd_retarget._operator_calibration import OperatorCalibration as OperatorCalibration
from spd_retarget._operator_calibration import known_operators as known_operators
from spd_retarget._operator_calibration import load_operator_calibration as load_operator_calibration
from spd_retarget._operator_calibration import operator_calibration_path as operator_calibration_path
from spd_retarget._operator_calibration import operators_dir as operators_dir
from spd_retarget._operator_calibration import read_operator_calibration as read_operator_calibration
from spd_retarget._operator_calibration import save_operator_calibration as save_operator_calibration
from spd_retarget._quaternion import mat_from_wxyz as mat_from_wxyz
from spd_retarget._quaternion import wxyz_from_mat as wxyz_from_mat
from spd_retarget._quaternion import wxyz_to_xyzw as wxyz_to_xyzw
from spd_retarget._quaternion import xyzw_to_wxyz as xyzw_to_wxyz
from spd_retarget._reference_poses import nominal_calibration as nominal_calibration
from spd_retarget._reference_poses import robot_reference_fingertips as robot_reference_fingertips
from spd_retarget._reference_poses import robot_reference_poses as robot_reference_poses
from spd_retarget._retargeter import HandInput as HandInput
from spd_retarget._retargeter import Retargeter as Retargeter
from spd_retarget._retargeter import RetargeterConfig as RetargeterConfig
from spd_retarget._retargeter import RetargetOutput as RetargetOutput
from spd_retarget._retargeter import RetargetStatus as RetargetStatus
from spd_retarget._smoothing import PoseSmoother as PoseSmoother
from spd_retarget._smoothing import SmoothingConfig as SmoothingConfig
from spd_retarget._synthetic_hand import CALIBRATION_POSES as CALIBRATION_POSES
from spd_retarget._synthetic_hand import SyntheticOperator as SyntheticOperator
from spd_retarget._synthetic_hand import SyntheticOperatorConfig as SyntheticOperatorConfig
from spd_retarget._synthetic_hand import palm_to_world as palm_to_world
from spd_retarget._synthetic_hand import pose_keypoints_palm as pose_keypoints_palm
from spd_retarget._view import serve_retarget_view as serve_retarget_view
from spd_retarget._wrist_ik import WristIK as WristIK
from spd_retarget._wrist_ik import WristIKConfig as WristIKConfig
from spd_retarget._wrist_ik import arm_submodel as arm_submodel

__version__ = "0.1.0"


def run_bench(argv: list[str] | None = None) -> dict:
    """`spd bench retarget`: per-tick retargeting latency; argv as the command's options, returns one JSON-able dict (keys name figure and unit)."""
    from spd_retarget._bench import run

    return run(list(argv or []))


__all__ = [
    "CALIBRATION_FORMAT",
    "CALIBRATION_POSES",
    "CALIBRATION_VERSION",
    "FINGERTIP_KEYPOINTS",
    "HAND_IK_METHODS",
    "KEYPOINT_CONVENTIONS",
    "MANUS_KEYPOINTS",
    "MAX_FIT_RESIDUAL_MM",
    "NOMINAL_OPERATOR",
    "OPERATORS_DIR_ENV",
    "OPERATOR_CALIBRATION_FORMAT",
    "OPERATOR_CALIBRATION_VERSION",
    "POSE_PROMPTS",
    "R_WORLD_WEBXR",
    "XRHAND_JOINTS",
    "BoxLimits",
    "CalibrationError",
    "CalibrationFileError",
    "CalibrationRecorder",
    "CalibrationResult",
    "CalibrationRoutine",
    "CalibrationRoutineConfig",
    "ClutchConfig",
    "DiffIK",
    "FingertipPositionsTask",
    "HandCalibration",
    "HandIK",
    "HandIKConfig",
    "HandInput",
    "HandKinematics",
    "InvalidInputError",
    "KeypointConvention",
    "MissingDependencyError",
    "MocapHandConfig",
    "OperatorCalibration",
    "PoseSmoother",
    "RetargetOutput",
    "RetargetStatus",
    "Retargeter",
    "RetargeterConfig",
    "SmoothingConfig",
    "SolverError",
    "SpdRetargetError",
    "SyntheticOperator",
    "SyntheticOperatorConfig",
    "UnknownChoiceError",
    "WristClutch",
    "WristIK",
    "WristIKConfig",
    "arm_submodel",
    "calibration_path",
    "calibration_samples_from_keypoints",
    "fingertips_in_palm",
    "fit_calibration",
    "installed_qp_solvers",
    "keypoints_in_palm",
    "keypoints_valid",
    "kinematic_hand_model",
    "known_operators",
    "load_calibration",
    "load_operator_calibration",
    "mat_from_wxyz",
    "mocap_hand_model",
    "nominal_calibration",
    "operator_calibration_path",
    "operators_dir",
    "palm_frame",
    "palm_to_world",
    "pose_keypoints_palm",
    "read_operator_calibration",
    "robot_reference_fingertips",
    "robot_reference_poses",
    "run_bench",
    "save_calibration",
    "save_operator_calibration",
    "serve_retarget_view",
    "wxyz_from_mat",
    "wxyz_to_xyzw",
    "xyzw_to_wxyz",
]
