"""One hand's finger calibration: an affine map per digit from operator to robot palm-frame fingertips.

For each digit d (thumb..pinky): `p_robot = A_d @ p_operator + b_d`, `A_d` (3, 3), `b_d` (3,) [m], both
points in the palm frame of the same side (`spd_retarget._keypoints`). The map is fitted by least squares
from calibration samples: the operator holds each pose of `CALIBRATION_POSES` (flat, fist, pinch of each
finger with the thumb, spread) for a moment; every tracked frame of that pose is one sample and maps to the
robot's fingertips in the same pose (`spd_retarget._reference_poses`). Seven poses give seven distinct
targets per digit for twelve unknowns per digit: enough for a well-posed affine fit; `ridge` (a pull towards
A = s I, with s the robot/human size ratio) keeps a digit well-posed when its poses are nearly coplanar.

Files: one small JSON per operator and side, versioned (`"format": "spd-retarget-hand-calibration"`,
`"version": 1`); `load_calibration` rejects other formats and versions with a clear error.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from spd_retarget._errors import CalibrationError, CalibrationFileError, InvalidInputError, check_choice
from spd_retarget._keypoints import fingertips_in_palm, keypoints_valid
from spd_retarget._synthetic_hand import CALIBRATION_POSES
from spd_sim import joints

CALIBRATION_FORMAT = "spd-retarget-hand-calibration"
CALIBRATION_VERSION = 1


@dataclasses.dataclass(frozen=True)
class HandCalibration:
    """Affine fingertip maps of one operator's hand. Arrays: A (5, 3, 3), b (5, 3) [m]; digits thumb..pinky."""

    operator: str
    side: str
    A: np.ndarray
    b: np.ndarray
    residual_mm: np.ndarray
    """(5,) RMS fit residual per digit [mm] over all samples."""
    num_samples: int = 0
    created_unix_s: float = 0.0

    def apply(self, p_operator_tips_m: np.ndarray) -> np.ndarray:
        """Operator fingertips (5, 3) [m], palm frame -> robot fingertip targets (5, 3) [m], robot palm frame."""
        p = np.asarray(p_operator_tips_m, dtype=np.float64)
        if p.shape != (5, 3):
            raise InvalidInputError(f"operator fingertips must have shape (5, 3), got {p.shape}")
        return np.matmul(self.A, p[:, :, None])[:, :, 0] + self.b

    def to_json_dict(self) -> dict:
        return {
            "format": CALIBRATION_FORMAT,
            "version": CALIBRATION_VERSION,
            "operator": self.operator,
            "side": self.side,
            "digits": list(joints.FINGERS),
            "A": self.A.tolist(),
            "b_m": self.b.tolist(),
            "residual_mm": self.residual_mm.tolist(),
            "num_samples": self.num_samples,
            "created_unix_s": self.created_unix_s,
        }


def scaled_identity_calibration(side: str, scale: float = 1.0, operator: str = "default") -> HandCalibration:
    """A = scale * I, b = 0 for every digit (no operator data)."""
    check_choice("side", side, joints.SIDES)
    return HandCalibration(
        operator, side, np.tile(scale * np.eye(3), (5, 1, 1)), np.zeros((5, 3)), np.zeros(5)
    )


def fit_calibration(
    operator_tips_m: Mapping[str, Sequence[np.ndarray] | np.ndarray],
    robot_tips_m: Mapping[str, np.ndarray],
    side: str,
    operator: str = "operator",
    ridge: float = 1e-4,
    ridge_scale: float = 1.0,
) -> HandCalibration:
    """Least-squares fit of the five digit maps.

    Args:
        operator_tips_m: pose -> samples (N, 5, 3) (or a list of (5, 3)) of operator fingertips [m] in the
            palm frame. Every pose in `CALIBRATION_POSES` must be present with at least one sample.
        robot_tips_m: pose -> robot fingertips (5, 3) [m] in the robot palm frame for that pose.
        ridge: Tikhonov weight [per sample] pulling A towards `ridge_scale * I` (b is free).
    """
    check_choice("side", side, joints.SIDES)
    missing = [p for p in CALIBRATION_POSES if p not in operator_tips_m or len(operator_tips_m[p]) == 0]
    if missing:
        raise CalibrationError(f"calibration needs samples of every pose; missing: {', '.join(missing)}")
    unknown = [p for p in operator_tips_m if p not in CALIBRATION_POSES]
    if unknown:
        raise CalibrationError(f"unknown calibration poses {unknown}; valid: {', '.join(CALIBRATION_POSES)}")
    X_list, Y_list = [], []
    for pose in CALIBRATION_POSES:
        samples = np.asarray(operator_tips_m[pose], dtype=np.float64).reshape(-1, 5, 3)
        target = np.asarray(robot_tips_m[pose], dtype=np.float64)
        if target.shape != (5, 3):
            raise InvalidInputError(f"robot_tips_m[{pose!r}] must have shape (5, 3), got {target.shape}")
        finite = np.all(np.isfinite(samples), axis=(1, 2))
        samples = samples[finite]
        if len(samples) == 0:
            raise CalibrationError(f"pose {pose!r} has no finite samples")
        X_list.append(samples)
        Y_list.append(np.broadcast_to(target, samples.shape))
    X = np.concatenate(X_list)  # (N, 5, 3)
    Y = np.concatenate(Y_list)
    n = X.shape[0]
    A = np.empty((5, 3, 3))
    b = np.empty((5, 3))
    residual_mm = np.empty(5)
    lam = ridge * n
    for d in range(5):
        Xd = np.hstack([X[:, d], np.ones((n, 1))])  # (N, 4)
        G = Xd.T @ Xd
        if np.linalg.matrix_rank(G[:3, :3] - np.outer(G[:3, 3], G[:3, 3]) / n, tol=1e-12) < 3 and ridge <= 0:
            raise CalibrationError(
                f"digit {joints.FINGERS[d]!r}: the calibration fingertips span fewer than 3 dimensions; "
                "hold each pose distinctly or use ridge > 0"
            )
        reg = np.diag([lam, lam, lam, 0.0])
        prior = np.vstack([ridge_scale * np.eye(3), np.zeros((1, 3))])  # (4, 3)
        theta = np.linalg.solve(G + reg, Xd.T @ Y[:, d] + reg @ prior)  # (4, 3)
        A[d] = theta[:3].T
        b[d] = theta[3]
        r = Xd @ theta - Y[:, d]
        residual_mm[d] = 1e3 * float(np.sqrt(np.mean(np.sum(r * r, axis=1))))
    return HandCalibration(operator, side, A, b, residual_mm, n, time.time())


def calibration_samples_from_keypoints(
    keypoints_by_pose: Mapping[str, Sequence[np.ndarray]], side: str, convention_name: str = "webxr"
) -> dict[str, np.ndarray]:
    """pose -> raw keypoint frames (each (25, 3)) -> pose -> palm-frame fingertips (N, 5, 3); drops invalid frames."""
    out = {}
    for pose, frames in keypoints_by_pose.items():
        tips = [fingertips_in_palm(k, side, convention_name) for k in frames if keypoints_valid(k)]
        out[pose] = np.array(tips).reshape(-1, 5, 3)
    return out


def calibration_path(directory: str | Path, operator: str, side: str) -> Path:
    """`<directory>/<operator>_<side>_hand.json`; operator names may use letters, digits, '-', '_' and '.'."""
    check_choice("side", side, joints.SIDES)
    if not operator or not all(c.isalnum() or c in "-_." for c in operator) or operator.startswith("."):
        raise InvalidInputError(
            f"operator name {operator!r} must be non-empty letters, digits, '-', '_', '.'"
        )
    return Path(directory) / f"{operator}_{side}_hand.json"


def save_calibration(calibration: HandCalibration, path: str | Path) -> Path:
    """Write the calibration as JSON (atomic: temp file, then rename). Returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(calibration.to_json_dict(), indent=1))
    tmp.replace(path)
    return path


def load_calibration(path: str | Path) -> HandCalibration:
    """Read a calibration file written by `save_calibration` (format version 1)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as e:
        raise CalibrationFileError(f"no calibration file at {path}") from e
    except (OSError, json.JSONDecodeError) as e:
        raise CalibrationFileError(f"{path} is not a readable JSON calibration file: {e}") from e
    return calibration_from_json_dict(data, str(path))


def calibration_from_json_dict(data: object, where: str) -> HandCalibration:
    """A `HandCalibration` from its JSON object (`to_json_dict`); `CalibrationFileError` names `where`."""
    if not isinstance(data, dict) or data.get("format") != CALIBRATION_FORMAT:
        raise CalibrationFileError(f"{where}: not a {CALIBRATION_FORMAT!r} file")
    if data.get("version") != CALIBRATION_VERSION:
        raise CalibrationFileError(
            f"{where}: calibration format version {data.get('version')!r} is not supported; "
            f"supported versions: {CALIBRATION_VERSION}"
        )
    try:
        side = check_choice("side", data["side"], joints.SIDES)
        A = np.array(data["A"], dtype=np.float64)
        b = np.array(data["b_m"], dtype=np.float64)
        residual = np.array(data["residual_mm"], dtype=np.float64)
        if A.shape != (5, 3, 3) or b.shape != (5, 3) or residual.shape != (5,):
            raise ValueError(f"shapes A {A.shape}, b_m {b.shape}, residual_mm {residual.shape}")
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise ValueError("non-finite A or b_m")
        return HandCalibration(
            str(data["operator"]),
            side,
            A,
            b,
            residual,
            int(data["num_samples"]),
            float(data["created_unix_s"]),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise CalibrationFileError(f"{where}: malformed calibration: {e}") from e


class CalibrationRecorder:
    """Collects an operator's calibration frames pose by pose, then fits (the live-calibration helper).

    `add(pose, keypoints)` per tracked frame while the operator holds `pose` (invalid frames are refused and
    counted); `missing_poses` says what is left; `fit()` fits against the robot reference poses.
    """

    def __init__(
        self, side: str, operator: str, convention_name: str = "webxr", min_frames_per_pose: int = 10
    ):
        check_choice("side", side, joints.SIDES)
        from spd_retarget._keypoints import convention

        convention(convention_name)
        self.side = side
        self.operator = operator
        self.convention_name = convention_name
        self.min_frames_per_pose = min_frames_per_pose
        self._tips: dict[str, list[np.ndarray]] = {pose: [] for pose in CALIBRATION_POSES}
        self.rejected_frames = 0

    def add(self, pose: str, keypoints: np.ndarray | None) -> bool:
        """Record one frame of `pose`; returns False (and counts it) when the keypoints are not valid."""
        check_choice("calibration pose", pose, CALIBRATION_POSES)
        if not keypoints_valid(keypoints):
            self.rejected_frames += 1
            return False
        self._tips[pose].append(fingertips_in_palm(keypoints, self.side, self.convention_name))
        return True

    @property
    def counts(self) -> dict[str, int]:
        return {pose: len(v) for pose, v in self._tips.items()}

    @property
    def missing_poses(self) -> tuple[str, ...]:
        return tuple(p for p, n in self.counts.items() if n < self.min_frames_per_pose)

    def fit(self, ridge: float = 1e-4) -> HandCalibration:
        if self.missing_poses:
            raise CalibrationError(
                f"need at least {self.min_frames_per_pose} valid frames of every pose; "
                f"missing or short: {', '.join(self.missing_poses)}"
            )
        from spd_retarget._reference_poses import robot_hand_scale, robot_reference_fingertips

        samples = {pose: np.array(v) for pose, v in self._tips.items()}
        return fit_calibration(
            samples,
            robot_reference_fingertips(self.side),
            self.side,
            self.operator,
            ridge=ridge,
            ridge_scale=robot_hand_scale(self.side),
        )
