"""The VR calibration tap: each tick's tracked keypoints reach the routine (timed by the tick clock), prompts
come out as the poses change, and the retargeter still drives the robot."""

from __future__ import annotations

import numpy as np

from spd_retarget import (
    CALIBRATION_POSES,
    CalibrationRoutine,
    CalibrationRoutineConfig,
    HandInput,
    SyntheticOperator,
    palm_to_world,
    pose_keypoints_palm,
)
from spd_vr._vr_calibration import CalibrationTap


def test_the_tap_feeds_tracked_ticks_to_the_routine_and_still_retargets():
    routine = CalibrationRoutine("ana", "webxr", CalibrationRoutineConfig(0.05, 0.1, 3))
    prompts: list[str] = []
    clock = {"t": 0.0}
    tap = CalibrationTap(routine, prompts.append, clock_s=lambda: clock["t"])
    op = SyntheticOperator()
    q0 = tap.q_rad.copy()
    while not routine.done:
        inputs = {}
        for side, sample in op.sample(0.0).items():
            p, R = op.wrist_pose(side, 0.0)
            k = palm_to_world(pose_keypoints_palm(routine.pose, side), p, R)
            inputs[side] = HandInput(sample.wrist_position_m, sample.wrist_quat_xyzw, k)
        tap.tick(inputs, clutch_engaged=True)
        clock["t"] += 1 / 60
        assert clock["t"] < 10.0
    assert tap.finished.is_set() and len(prompts) == len(CALIBRATION_POSES)
    assert prompts[-1].startswith("Calibration poses done")
    assert not np.array_equal(tap.q_rad, q0)  # the hands followed the poses meanwhile
    assert routine.fit().accepted


def test_untracked_ticks_do_not_advance_the_routine():
    routine = CalibrationRoutine("ana", "webxr", CalibrationRoutineConfig(0.05, 0.1, 3))
    tap = CalibrationTap(routine, clock_s=lambda: 5.0)
    tap.tick({}, clutch_engaged=False)
    tap.tick({"left": None, "right": None}, clutch_engaged=True)
    assert routine.pose == "flat" and sum(routine.recorders["left"].counts.values()) == 0
