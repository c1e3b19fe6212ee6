"""The operator's finger calibration on the real-robot path: the glove routine (`spd calibrate --source
glove`), the leader's retargeter loading the file, the setting checked at build, the episode metadata."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spd_hw import ConfigError, calibrate_with_gloves
from spd_hw._glove import GLOVE_SOURCES
from spd_hw._leader import leader_retargeter
from spd_hw._node_settings import LeaderSettings
from spd_hw._teleop import RobotTeleopConfig, SimTeleopConfig, robot_station, sim_station
from spd_retarget import (
    POSE_PROMPTS,
    SyntheticOperator,
    nominal_calibration,
    palm_to_world,
    pose_keypoints_palm,
    save_operator_calibration,
)


class _PromptFollowingGlove:
    """A glove source whose operator holds the pose of the last prompt printed (set by `follow`)."""

    pose = "flat"

    @classmethod
    def follow(cls, text: str) -> None:
        for pose, words in POSE_PROMPTS.items():
            if words in text:
                cls.pose = pose

    def read(self) -> np.ndarray:
        out = np.empty((2, 25, 3))
        for k, side in enumerate(("left", "right")):
            p, R = SyntheticOperator().wrist_pose(side, 0.0)
            out[k] = palm_to_world(pose_keypoints_palm(self.pose, side, scale=1.08), p, R)
        return out


def test_glove_calibration_follows_the_prompts_and_fits_both_hands(monkeypatch):
    from spd_retarget import CalibrationRoutineConfig

    monkeypatch.setitem(GLOVE_SOURCES, "emulated", _PromptFollowingGlove)
    prompts: list[str] = []

    def on_prompt(text: str) -> None:
        prompts.append(text)
        _PromptFollowingGlove.follow(text)

    result = calibrate_with_gloves(
        "ana",
        "emulated",
        routine_config=CalibrationRoutineConfig(0.1, 0.2, 5),
        timeout_s=60,
        on_prompt=on_prompt,
    )
    assert result.accepted and len(prompts) == 8
    # a hand 8 % larger than the nominal one: the fit scales it back (A about 1/1.08 of the nominal's)
    ratio = np.linalg.norm(result.hands["right"].A, axis=(1, 2)) / np.linalg.norm(
        nominal_calibration("right").A, axis=(1, 2)
    )
    assert np.allclose(ratio, 1 / 1.08, atol=0.03)


def _saved(tmp_path):
    hands = {
        s: dataclasses.replace(nominal_calibration(s), operator="ana", A=1.1 * nominal_calibration(s).A)
        for s in ("left", "right")
    }
    return save_operator_calibration("ana", hands, "webxr", tmp_path)


def test_the_leader_retargeter_applies_the_operator_file(tmp_path):
    saved = _saved(tmp_path)
    rt = leader_retargeter(LeaderSettings(operator="operator", operator_calibration=str(saved.path)))
    assert np.array_equal(rt.calibrations["left"].A, saved.hands["left"].A)
    nominal = leader_retargeter(LeaderSettings(operator="operator"))
    assert np.array_equal(nominal.calibrations["left"].A, nominal_calibration("left").A)


def test_a_missing_calibration_file_is_refused_at_build(tmp_path):
    with pytest.raises(ConfigError, match=r"operator_calibration .* is not a file; run `spd calibrate"):
        LeaderSettings(operator="operator", operator_calibration=str(tmp_path / "nobody.json"))


def test_episodes_record_the_calibration_hash(tmp_path):
    saved = _saved(tmp_path)
    sim = sim_station(SimTeleopConfig(operator_calibration=str(saved.path)))
    assert sim.leader.operator_calibration == str(saved.path)
    assert sim.metadata["calibration"]["hands"]["operator_calibration_sha256"] == saved.sha256
    robot = robot_station(RobotTeleopConfig(operator_calibration=str(saved.path)))
    assert robot.metadata["calibration"]["hands"]["operator_calibration_version"] == "1"
    assert robot.leader.operator_calibration == str(saved.path)
    assert (
        sim_station(SimTeleopConfig()).metadata["calibration"]["hands"]["operator_calibration"] == "nominal"
    )
