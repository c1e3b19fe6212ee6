"""The guided calibration routine: prompt each pose, record the held frames, fit both hands, judge the fit.

    routine = CalibrationRoutine("ana", source="webxr")
    print(routine.prompt)                                  # show it (page, terminal)
    for t_s, keypoints in frames:                          # (25, 3) per side [m] in the source's frame, or None
        if (new := routine.add_frame(t_s, keypoints)) is not None:
            print(new)                                     # the next pose's prompt (or "done")
        if routine.done: break
    result = routine.fit()                                 # CalibrationError when a fit is too poor

Per pose of `CALIBRATION_POSES`: `settle_s` after the prompt for the operator to get there (frames ignored),
then `hold_s` of recorded frames; the pose is finished once that time is over and each hand has at least
`min_frames_per_pose` valid frames (an untracked hand extends the pose and the prompt says so). Time is the
frames' own timestamps, so a replayed or emulated stream runs the routine exactly as a live one.

The fit (`fit_calibration` per hand, towards the robot reference poses) is accepted when every digit's RMS
residual is at most `max_residual_mm` (default `MAX_FIT_RESIDUAL_MM`): the nominal synthetic hand fits to
6.9 mm (thumb) because the robot's poses are not an exact affine image of a human hand's; a residual well
above it means the operator did not hold the prompted poses (or tracking failed) and the map would be wrong.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from spd_retarget._errors import CalibrationError, InvalidInputError, check_choice
from spd_retarget._hand_calibration import CalibrationRecorder, HandCalibration
from spd_retarget._keypoints import KEYPOINT_CONVENTIONS
from spd_retarget._synthetic_hand import CALIBRATION_POSES
from spd_sim import joints

MAX_FIT_RESIDUAL_MM = 10.0
"""Largest accepted per-digit RMS fit residual [mm] (the nominal hand's worst digit: 6.9 mm)."""

POSE_PROMPTS: dict[str, str] = {
    "flat": "Hold both hands flat, fingers straight and together",
    "fist": "Make a fist with both hands",
    "pinch_index": "Pinch thumb and index fingertips together, both hands",
    "pinch_middle": "Pinch thumb and middle fingertips together, both hands",
    "pinch_ring": "Pinch thumb and ring fingertips together, both hands",
    "pinch_pinky": "Pinch thumb and little fingertips together, both hands",
    "spread": "Spread all fingers wide, both hands",
}
"""What the operator is asked to do for each calibration pose."""


@dataclasses.dataclass(frozen=True)
class CalibrationRoutineConfig:
    settle_s: float = 1.5
    """Time after a prompt before frames count [s] (the operator moves into the pose)."""
    hold_s: float = 2.0
    """Time of recorded frames per pose [s]."""
    min_frames_per_pose: int = 10
    """Valid frames per pose and hand needed before the routine moves on."""
    max_residual_mm: float = MAX_FIT_RESIDUAL_MM
    ridge: float = 1e-4
    """Tikhonov weight of the fit (`fit_calibration`)."""

    def __post_init__(self) -> None:
        if not (self.settle_s >= 0 and self.hold_s > 0 and self.min_frames_per_pose >= 1):
            raise InvalidInputError(
                f"calibration routine needs settle_s >= 0, hold_s > 0, min_frames_per_pose >= 1; got {self}"
            )
        if not self.max_residual_mm > 0:
            raise InvalidInputError(f"max_residual_mm must be positive [mm], got {self.max_residual_mm}")


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """The fitted hands and the judgement of the fit."""

    hands: Mapping[str, HandCalibration]
    max_residual_mm: float
    accepted: bool

    def report(self) -> str:
        """Residuals per hand and digit [mm], one line per hand."""
        lines = []
        for side, cal in self.hands.items():
            digits = ", ".join(f"{d} {r:.1f}" for d, r in zip(joints.FINGERS, cal.residual_mm, strict=True))
            lines.append(f"{side} hand RMS residual [mm]: {digits} ({cal.num_samples} frames)")
        return "\n".join(lines)


class CalibrationRoutine:
    """The guided pose routine for one operator (both hands); feed it frames with `add_frame`."""

    def __init__(
        self,
        operator: str,
        source: str = "webxr",
        config: CalibrationRoutineConfig = CalibrationRoutineConfig(),
    ):
        check_choice("calibration source", source, KEYPOINT_CONVENTIONS)
        self.operator = operator
        self.source = source
        self.config = config
        self.recorders = {
            side: CalibrationRecorder(side, operator, source, config.min_frames_per_pose)
            for side in joints.SIDES
        }
        self._index = 0
        self._pose_start_s: float | None = None
        self._waiting_for: tuple[str, ...] = ()

    @property
    def pose(self) -> str | None:
        """The pose being asked for, or None when the routine is done."""
        return CALIBRATION_POSES[self._index] if self._index < len(CALIBRATION_POSES) else None

    @property
    def done(self) -> bool:
        return self.pose is None

    @property
    def prompt(self) -> str:
        """The text to show the operator now."""
        if self.pose is None:
            return "Calibration poses done: fitting"
        step = f"Pose {self._index + 1} of {len(CALIBRATION_POSES)}: {POSE_PROMPTS[self.pose]}"
        if self._waiting_for:
            step += f" (waiting for the {' and '.join(self._waiting_for)} hand to be tracked)"
        return step

    def add_frame(self, t_s: float, keypoints: Mapping[str, np.ndarray | None]) -> str | None:
        """One tracked frame at time `t_s` [s] (any monotonic clock): side -> (25, 3) keypoints [m] in the
        source's frame, or None (not tracked). Returns the new prompt when it changed, else None."""
        if self.pose is None:
            return None
        if self._pose_start_s is None:
            self._pose_start_s = float(t_s)
        elapsed = float(t_s) - self._pose_start_s
        if elapsed >= self.config.settle_s:
            for side in joints.SIDES:
                self.recorders[side].add(self.pose, keypoints.get(side))
        if elapsed < self.config.settle_s + self.config.hold_s:
            return None
        before = self.prompt
        self._waiting_for = tuple(
            s for s in joints.SIDES if self.recorders[s].counts[self.pose] < self.config.min_frames_per_pose
        )
        if not self._waiting_for:
            self._index += 1
            self._pose_start_s = None
        return self.prompt if self.prompt != before else None

    def fit(self) -> CalibrationResult:
        """Fit both hands; `accepted` when every digit's residual is within `max_residual_mm`."""
        if not self.done:
            raise CalibrationError(f"the routine is not finished: still at pose {self.pose!r}")
        hands = {side: rec.fit(ridge=self.config.ridge) for side, rec in self.recorders.items()}
        worst = float(max(np.max(h.residual_mm) for h in hands.values()))
        return CalibrationResult(hands, worst, worst <= self.config.max_residual_mm)
