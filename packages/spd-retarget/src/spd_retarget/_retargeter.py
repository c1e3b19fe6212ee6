"""`Retargeter`: the 60 Hz tick API. Operator wrists + hand keypoints + clutch -> 56-D robot joint target.

Per tick and side:
    wrist pose (tracking frame, x-y-z-w) -> WristClutch -> PoseSmoother -> WristIK (mink, both arms)
    25 keypoints -> palm frame -> HandCalibration (affine per digit) -> PointSmoother -> HandIK (22 joints)
Output: `q_rad` (56,) in `spd_sim.joints` order (left arm, left hand, right arm, right hand), always finite
and inside `JOINT_LIMITS_RAD`, plus a `RetargetStatus`.

Tracking loss: a missing wrist pose (None) or one with NaN holds the arm target; missing, NaN or degenerate
keypoints hold the hand's last command. Either is reported in `status.wrist_tracking_lost` /
`status.hand_tracking_lost`; nothing invalid reaches the IK or the output.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping

import numpy as np

from spd_retarget._clutch import ClutchConfig, WristClutch
from spd_retarget._errors import InvalidInputError, check_choice
from spd_retarget._hand_calibration import HandCalibration
from spd_retarget._hand_ik import HandIK, HandIKConfig
from spd_retarget._keypoints import NUM_KEYPOINTS, convention, fingertips_in_palm, keypoints_valid
from spd_retarget._quaternion import xyzw_to_wxyz
from spd_retarget._smoothing import PointSmoother, PoseSmoother, SmoothingConfig
from spd_retarget._wrist_ik import WristIK, WristIKConfig
from spd_sim import RobotConfig, home_qpos, joints


@dataclasses.dataclass(frozen=True)
class HandInput:
    """One side's operator input for one tick. Any field may be None when that part is not tracked."""

    wrist_position_m: np.ndarray | None
    """(3,) [m] in the tracking frame (WebXR reference space by default: y up)."""
    wrist_quat_xyzw: np.ndarray | None
    """(4,) x-y-z-w (WebXR order; use `quaternion.wxyz_to_xyzw` for MuJoCo-order sources)."""
    keypoints_m: np.ndarray | None = None
    """(25, 3) in `RetargeterConfig.keypoint_convention` order and units, or None."""


@dataclasses.dataclass(frozen=True)
class RetargeterConfig:
    wrist_ik: WristIKConfig = WristIKConfig()
    hand_ik: HandIKConfig = HandIKConfig()
    clutch: ClutchConfig = ClutchConfig()
    smoothing: SmoothingConfig = SmoothingConfig()
    keypoint_convention: str = "webxr"
    robot: RobotConfig = RobotConfig()


@dataclasses.dataclass(frozen=True)
class RetargetStatus:
    wrist_tracking_lost: dict[str, bool]
    hand_tracking_lost: dict[str, bool]
    clutch_engaged: dict[str, bool]
    interpolating: dict[str, bool]
    """True while a wrist target ramps over a jump > 8 cm."""
    wrist_targets: dict[str, tuple[np.ndarray, np.ndarray]]
    """Smoothed wrist target per side: (p_world (3,) [m], wxyz_world (4,))."""
    fingertip_targets_m: dict[str, np.ndarray]
    """Robot palm-frame fingertip targets (5, 3) [m] sent to the hand IK (last valid ones when lost)."""
    timings_ms: dict[str, float]
    """`wrist_ik_ms` (both arms), `hand_ik_ms` (both hands), `total_ms` (the whole tick)."""

    @property
    def tracking_lost(self) -> bool:
        return any(self.wrist_tracking_lost.values()) or any(self.hand_tracking_lost.values())


@dataclasses.dataclass(frozen=True)
class RetargetOutput:
    q_rad: np.ndarray
    """(56,) joint targets [rad], `spd_sim.joints.JOINT_NAMES` order."""
    status: RetargetStatus


class Retargeter:
    """Stateful retargeting of both sides; call `tick` once per control period (60 Hz)."""

    def __init__(
        self,
        config: RetargeterConfig = RetargeterConfig(),
        calibrations: Mapping[str, HandCalibration] | None = None,
        q_init_rad: np.ndarray | None = None,
    ):
        convention(config.keypoint_convention)  # validates the name
        self.config = config
        self.wrist_ik = WristIK(config.wrist_ik, config.robot)
        self.hand_ik = {side: HandIK(side, config.hand_ik) for side in joints.SIDES}
        self.calibrations: dict[str, HandCalibration] = {}
        for side in joints.SIDES:
            cal = (calibrations or {}).get(side)
            self.set_calibration(side, cal)
        self._tip_smoothers = {side: PointSmoother(config.smoothing.fingertip_alpha) for side in joints.SIDES}
        self.reset(home_qpos() if q_init_rad is None else q_init_rad)

    def set_calibration(self, side: str, calibration: HandCalibration | None) -> None:
        """Install an operator's calibration for `side`; None installs the nominal one."""
        check_choice("side", side, joints.SIDES)
        if calibration is None:
            from spd_retarget._reference_poses import nominal_calibration

            calibration = nominal_calibration(side)
        if calibration.side != side:
            raise InvalidInputError(f"calibration is for the {calibration.side} hand, not the {side} hand")
        self.calibrations[side] = calibration

    def reset(self, q_rad: np.ndarray) -> None:
        """Restart from a robot state (56,) [rad]: clutches disengage, targets = that state's wrist poses."""
        q = np.asarray(q_rad, dtype=np.float64)
        if q.shape != (joints.NUM_JOINTS,) or not np.all(np.isfinite(q)):
            raise InvalidInputError(f"q_rad must be finite with shape ({joints.NUM_JOINTS},), got {q.shape}")
        q = joints.clip_to_limits(q)
        self.wrist_ik.reset({s: q[joints.arm_slice(s)] for s in joints.SIDES})
        self.clutches: dict[str, WristClutch] = {}
        self.smoothers: dict[str, PoseSmoother] = {}
        for side in joints.SIDES:
            p, wxyz = self.wrist_ik.wrist_pose(side)
            self.clutches[side] = WristClutch(p, wxyz, self.config.clutch)
            self.smoothers[side] = PoseSmoother(p, wxyz, self.config.smoothing)
            self.hand_ik[side].reset(q[joints.hand_slice(side)])
            self._tip_smoothers[side].reset(self.hand_ik[side].fingertips_m())
        self.q_rad = q.copy()

    def tick(
        self, inputs: Mapping[str, HandInput | None], clutch_engaged: bool | Mapping[str, bool]
    ) -> RetargetOutput:
        """One control tick. `inputs[side]` may be missing or None (nothing tracked for that side)."""
        t0 = time.perf_counter()
        for side in inputs:
            check_choice("side", side, joints.SIDES)
        engaged = (
            {s: bool(clutch_engaged) for s in joints.SIDES}
            if isinstance(clutch_engaged, bool | np.bool_)
            else {s: bool(clutch_engaged.get(s, False)) for s in joints.SIDES}
        )
        wrist_lost: dict[str, bool] = {}
        hand_lost: dict[str, bool] = {}
        targets = {}
        for side in joints.SIDES:
            inp = inputs.get(side)
            p, quat = (None, None) if inp is None else (inp.wrist_position_m, inp.wrist_quat_xyzw)
            wxyz = None
            if p is not None and quat is not None:
                p = np.asarray(p, dtype=np.float64)
                quat = np.asarray(quat, dtype=np.float64)
                if p.shape != (3,) or quat.shape != (4,):
                    raise InvalidInputError(
                        f"{side} wrist: position must be (3,) and quaternion (4,) x-y-z-w, got {p.shape}, {quat.shape}"
                    )
                wxyz = xyzw_to_wxyz(quat)
            wrist_lost[side] = not (
                wxyz is not None and np.isfinite(np.sum(p) + np.sum(wxyz)) and np.dot(wxyz, wxyz) > 1e-12
            )
            raw = self.clutches[side].update(
                engaged[side], None if wrist_lost[side] else p, None if wrist_lost[side] else wxyz
            )
            targets[side] = self.smoothers[side].update(*raw)
        t1 = time.perf_counter()
        q_arms = self.wrist_ik.step(targets)
        t2 = time.perf_counter()
        q = self.q_rad.copy()
        tips = {}
        for side in joints.SIDES:
            q[joints.arm_slice(side)] = q_arms[side]
            inp = inputs.get(side)
            k = None if inp is None else inp.keypoints_m
            if k is not None and np.shape(k) != (NUM_KEYPOINTS, 3):
                raise InvalidInputError(
                    f"{side} keypoints must have shape ({NUM_KEYPOINTS}, 3), got {np.shape(k)}"
                )
            hand_lost[side] = not keypoints_valid(k)
            if hand_lost[side]:
                tips[side] = self._tip_smoothers[side].value
                continue  # hold the last hand command
            op_tips = fingertips_in_palm(k, side, self.config.keypoint_convention)
            robot_tips = self._tip_smoothers[side].update(self.calibrations[side].apply(op_tips))
            tips[side] = robot_tips
            q[joints.hand_slice(side)] = self.hand_ik[side].solve(robot_tips)
        t3 = time.perf_counter()
        q = joints.clip_to_limits(q)
        if not np.all(np.isfinite(q)):  # cannot happen with valid IK; never let it reach the robot
            q = self.q_rad.copy()
        self.q_rad = q
        t4 = time.perf_counter()
        status = RetargetStatus(
            wrist_tracking_lost=wrist_lost,
            hand_tracking_lost=hand_lost,
            clutch_engaged={s: self.clutches[s].engaged for s in joints.SIDES},
            interpolating={s: self.smoothers[s].ramping for s in joints.SIDES},
            wrist_targets=targets,
            fingertip_targets_m=tips,
            timings_ms={
                "wrist_ik_ms": 1e3 * (t2 - t1),
                "hand_ik_ms": 1e3 * (t3 - t2),
                "total_ms": 1e3 * (t4 - t0),
            },
        )
        return RetargetOutput(q.copy(), status)
