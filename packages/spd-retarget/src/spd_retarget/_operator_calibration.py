"""An operator's calibration file: both hands' affine finger maps in one versioned JSON per operator.

    ~/.spd/operators/<operator>.json     (directory: `operators_dir()`: the argument, else $SPD_OPERATORS_DIR,
                                          else ~/.spd/operators)
    {"format": "spd-operator-calibration", "version": 1, "operator": "ana", "source": "webxr",
     "created_unix_s": ..., "max_residual_mm": ..., "hands": {"left": <hand calibration>, "right": ...}}

Each hand entry is the `HandCalibration` JSON of `spd_retarget._hand_calibration` (A (5, 3, 3), b_m (5, 3) [m],
residual_mm (5,)). `spd calibrate --operator NAME` writes it; `spd collect` / `spd teleop` / `spd deploy
--real` with `--operator NAME` load it with `load_operator_calibration`, which names the known operators when
the file is missing. `NOMINAL_OPERATOR` ("nominal") is the nominal synthetic hand's map, only when asked for.
An episode records which calibration drove it: `OperatorCalibration.provenance()` (operator, file sha256 and
format version).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from spd_retarget._errors import CalibrationFileError, InvalidInputError, check_choice
from spd_retarget._hand_calibration import HandCalibration, calibration_from_json_dict
from spd_retarget._keypoints import KEYPOINT_CONVENTIONS
from spd_sim import joints

OPERATOR_CALIBRATION_FORMAT = "spd-operator-calibration"
OPERATOR_CALIBRATION_VERSION = 1
OPERATORS_DIR_ENV = "SPD_OPERATORS_DIR"
"""Environment variable that overrides the default operators directory (~/.spd/operators)."""
NOMINAL_OPERATOR = "nominal"
"""The operator name that asks for the nominal map (no file)."""


def operators_dir(directory: str | os.PathLike | None = None) -> Path:
    """Where operator files live: `directory`, else $SPD_OPERATORS_DIR, else ~/.spd/operators."""
    if directory is not None:
        return Path(directory)
    env = os.environ.get(OPERATORS_DIR_ENV)
    return Path(env) if env else Path.home() / ".spd" / "operators"


def _check_operator_name(operator: str) -> str:
    if not operator or not all(c.isalnum() or c in "-_." for c in operator) or operator.startswith("."):
        raise InvalidInputError(
            f"operator name {operator!r} must be non-empty letters, digits, '-', '_', '.'"
        )
    return operator


def operator_calibration_path(operator: str, directory: str | os.PathLike | None = None) -> Path:
    """`<operators_dir>/<operator>.json`."""
    return operators_dir(directory) / f"{_check_operator_name(operator)}.json"


def known_operators(directory: str | os.PathLike | None = None) -> list[str]:
    """Operators with a calibration file in the directory, sorted."""
    d = operators_dir(directory)
    return sorted(p.stem for p in d.glob("*.json")) if d.is_dir() else []


@dataclasses.dataclass(frozen=True)
class OperatorCalibration:
    """Both hands' calibrations of one operator, and where they came from."""

    operator: str
    hands: Mapping[str, HandCalibration]
    """side -> `HandCalibration` (both sides)."""
    source: str
    """Keypoint convention the operator was tracked in (`KEYPOINT_CONVENTIONS`: webxr, manus, ...) or "nominal"."""
    version: int = OPERATOR_CALIBRATION_VERSION
    sha256: str = ""
    """sha256 of the file's bytes (hex); "nominal" for the nominal map."""
    path: Path | None = None
    created_unix_s: float = 0.0

    @property
    def max_residual_mm(self) -> float:
        """Largest per-digit RMS fit residual over both hands [mm]."""
        return float(max(np.max(h.residual_mm) for h in self.hands.values()))

    def provenance(self) -> dict[str, str]:
        """What an episode records about the calibration that drove it (string values)."""
        return {
            "operator_calibration": self.operator,
            "operator_calibration_sha256": self.sha256,
            "operator_calibration_version": str(self.version),
            "operator_calibration_source": self.source,
        }

    def to_json_dict(self) -> dict:
        return {
            "format": OPERATOR_CALIBRATION_FORMAT,
            "version": OPERATOR_CALIBRATION_VERSION,
            "operator": self.operator,
            "source": self.source,
            "created_unix_s": self.created_unix_s,
            "max_residual_mm": self.max_residual_mm,
            "hands": {side: self.hands[side].to_json_dict() for side in joints.SIDES},
        }


def _check_hands(hands: Mapping[str, HandCalibration]) -> None:
    missing = [s for s in joints.SIDES if s not in hands]
    if missing:
        raise InvalidInputError(f"an operator calibration needs both hands; missing: {', '.join(missing)}")
    for side in joints.SIDES:
        if hands[side].side != side:
            raise InvalidInputError(f"hands[{side!r}] is a calibration of the {hands[side].side} hand")


def save_operator_calibration(
    operator: str,
    hands: Mapping[str, HandCalibration],
    source: str,
    directory: str | os.PathLike | None = None,
) -> OperatorCalibration:
    """Write `<operators_dir>/<operator>.json` atomically (temp file, rename); returns it as loaded back."""
    check_choice("calibration source", source, KEYPOINT_CONVENTIONS)
    _check_hands(hands)
    path = operator_calibration_path(operator, directory)
    cal = OperatorCalibration(operator, dict(hands), source, created_unix_s=time.time())
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(cal.to_json_dict(), indent=1))
    tmp.replace(path)
    return read_operator_calibration(path)


def nominal_operator_calibration() -> OperatorCalibration:
    """The nominal synthetic hand's maps for both hands (`nominal_calibration`), named "nominal"."""
    from spd_retarget._reference_poses import nominal_calibration

    hands = {side: nominal_calibration(side) for side in joints.SIDES}
    return OperatorCalibration(NOMINAL_OPERATOR, hands, NOMINAL_OPERATOR, sha256=NOMINAL_OPERATOR)


def load_operator_calibration(
    operator: str, directory: str | os.PathLike | None = None
) -> OperatorCalibration:
    """The calibration of `operator` from the operators directory; `NOMINAL_OPERATOR` gives the nominal map.
    A missing file raises `CalibrationFileError` naming the directory and the operators it knows."""
    if operator == NOMINAL_OPERATOR:
        return nominal_operator_calibration()
    path = operator_calibration_path(operator, directory)
    if not path.exists():
        known = known_operators(directory)
        raise CalibrationFileError(
            f"no calibration for operator {operator!r} in {path.parent}; known operators: "
            f"{', '.join(known) if known else 'none'}; run `spd calibrate --operator {operator}`, or pass "
            f"--operator {NOMINAL_OPERATOR} for the nominal map"
        )
    return read_operator_calibration(path)


def read_operator_calibration(path: str | os.PathLike) -> OperatorCalibration:
    """Read one operator file (format version 1); `CalibrationFileError` names the file and the problem."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        data = json.loads(raw)
    except FileNotFoundError as e:
        raise CalibrationFileError(f"no operator calibration file at {path}") from e
    except (OSError, ValueError) as e:
        raise CalibrationFileError(f"{path} is not a readable JSON operator calibration: {e}") from e
    if not isinstance(data, dict) or data.get("format") != OPERATOR_CALIBRATION_FORMAT:
        raise CalibrationFileError(f"{path}: not a {OPERATOR_CALIBRATION_FORMAT!r} file")
    if data.get("version") != OPERATOR_CALIBRATION_VERSION:
        raise CalibrationFileError(
            f"{path}: operator calibration version {data.get('version')!r} is not supported; "
            f"supported versions: {OPERATOR_CALIBRATION_VERSION}"
        )
    try:
        hands = {
            side: calibration_from_json_dict(data["hands"][side], f"{path} (hands.{side})")
            for side in joints.SIDES
        }
        wrong = [s for s, h in hands.items() if h.side != s]
        if wrong:
            raise ValueError(f"hands {wrong} hold the other side's calibration")
        return OperatorCalibration(
            operator=str(data["operator"]),
            hands=hands,
            source=str(data["source"]),
            version=int(data["version"]),
            sha256=hashlib.sha256(raw).hexdigest(),
            path=path,
            created_unix_s=float(data["created_unix_s"]),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise CalibrationFileError(f"{path}: malformed operator calibration: {e!r}") from e
