"""The guided calibration routine and the operator file, driven by an emulated operator: the synthetic hand
holds whatever pose the routine prompts, its fingertips distorted by a known per-digit affine map."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from spd_retarget import (
    CALIBRATION_POSES,
    MAX_FIT_RESIDUAL_MM,
    NOMINAL_OPERATOR,
    OPERATORS_DIR_ENV,
    CalibrationError,
    CalibrationFileError,
    CalibrationRoutine,
    CalibrationRoutineConfig,
    fit_calibration,
    load_operator_calibration,
    nominal_calibration,
    operators_dir,
    palm_to_world,
    pose_keypoints_palm,
    read_operator_calibration,
    robot_reference_fingertips,
    save_operator_calibration,
)
from spd_retarget._keypoints import FINGERTIP_KEYPOINTS
from spd_retarget._synthetic_hand import R_WEBXR_PALM_DOWN
from spd_sim import joints

FAST = CalibrationRoutineConfig(settle_s=0.1, hold_s=0.2, min_frames_per_pose=5)
RATE_HZ = 60.0


def distortion(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A known per-digit affine map D (5, 3, 3), e (5, 3) [m]: this operator's fingertips = D p + e for the
    nominal hand's p (a bigger or smaller, sheared hand, and offset tips)."""
    rng = np.random.default_rng(seed)
    D = np.array(
        [np.eye(3) * rng.uniform(0.85, 1.15) + rng.normal(scale=0.05, size=(3, 3)) for _ in range(5)]
    )
    return D, rng.normal(scale=0.008, size=(5, 3))


def emulated_frame(pose: str, side: str, D, e, wrong_pose: dict[str, str] | None = None) -> np.ndarray:
    """World (WebXR) keypoints (25, 3) of the emulated operator holding `pose` (or what `wrong_pose` maps it
    to): palm-defining keypoints as the nominal hand, fingertips distorted by (D, e) in the palm frame."""
    held = (wrong_pose or {}).get(pose, pose)
    k = pose_keypoints_palm(held, side)
    tips = k[list(FINGERTIP_KEYPOINTS)]
    k[list(FINGERTIP_KEYPOINTS)] = np.einsum("dij,dj->di", D, tips) + e
    centre = np.array([0.2 if side == "right" else -0.2, 1.1, -0.35])
    return palm_to_world(k, centre, R_WEBXR_PALM_DOWN if side == "right" else _left_palm_down())


def _left_palm_down() -> np.ndarray:
    M = np.diag([-1.0, 1.0, 1.0])
    return M @ R_WEBXR_PALM_DOWN @ np.diag([1.0, -1.0, 1.0])


def run_routine(routine: CalibrationRoutine, D, e, wrong_pose=None, untracked_until_s=0.0) -> list[str]:
    """Feed 60 Hz frames of the emulated operator following the prompts until the routine is done."""
    prompts = [routine.prompt]
    t = 0.0
    while not routine.done:
        frame = {
            side: None
            if t < untracked_until_s and side == "left"
            else emulated_frame(routine.pose, side, D, e, wrong_pose)
            for side in joints.SIDES
        }
        new = routine.add_frame(t, frame)
        if new is not None:
            prompts.append(new)
        t += 1.0 / RATE_HZ
        assert t < 60.0, "the routine never finished"
    return prompts


def _nominal_fit(side: str, ridge: float, counts: dict[str, int]):
    """The nominal hand's fit with the same frames per pose (the weights of the least-squares fit)."""
    samples = {
        p: np.repeat(pose_keypoints_palm(p, side)[list(FINGERTIP_KEYPOINTS)][None], counts[p], axis=0)
        for p in CALIBRATION_POSES
    }
    return fit_calibration(samples, robot_reference_fingertips(side), side, "nominal", ridge=ridge)


@pytest.mark.parametrize("ridge", [0.0, FAST.ridge])
def test_a_known_affine_distortion_is_recovered_within_the_residual_bound(ridge):
    D, e = distortion(3)
    routine = CalibrationRoutine("ana", "webxr", dataclasses.replace(FAST, ridge=ridge))
    prompts = run_routine(routine, D, e)
    assert len(prompts) == len(CALIBRATION_POSES) + 1 and "Pose 1 of 7" in prompts[0]
    result = routine.fit()
    assert result.accepted and result.max_residual_mm <= MAX_FIT_RESIDUAL_MM
    for side in joints.SIDES:
        cal, nominal = result.hands[side], _nominal_fit(side, ridge, routine.recorders[side].counts)
        if ridge == 0.0:  # least squares is affine-equivariant: the fit undoes the distortion exactly
            assert np.allclose(np.einsum("dij,djk->dik", cal.A, D), nominal.A, atol=1e-6)
            assert np.allclose(cal.residual_mm, nominal.residual_mm, atol=1e-6)
        # the operator's fingertips map where the nominal hand's do, on every pose (mm-level with the ridge)
        for pose in CALIBRATION_POSES:
            nominal_tips = pose_keypoints_palm(pose, side)[list(FINGERTIP_KEYPOINTS)]
            op_tips = np.einsum("dij,dj->di", D, nominal_tips) + e
            err_m = np.abs(cal.apply(op_tips) - nominal.apply(nominal_tips)).max()
            assert err_m < (1e-6 if ridge == 0.0 else 3e-3), (side, pose, err_m)
        assert all(abs(n - FAST.hold_s * RATE_HZ) <= 1 for n in routine.recorders[side].counts.values())
    assert "left hand RMS residual [mm]: thumb" in result.report()


def test_an_operator_who_holds_the_wrong_poses_fails_the_fit():
    D, e = distortion(4)
    routine = CalibrationRoutine("ana", "webxr", FAST)
    run_routine(routine, D, e, wrong_pose={"fist": "spread", "spread": "fist", "pinch_ring": "flat"})
    result = routine.fit()
    assert not result.accepted and result.max_residual_mm > MAX_FIT_RESIDUAL_MM


@pytest.mark.parametrize("factor, accepted", [(0.98, False), (1.02, True)])
def test_the_acceptance_bound_is_the_worst_digit_residual(factor, accepted):
    D, e = distortion(5)
    routine = CalibrationRoutine("ana", "webxr", FAST)
    run_routine(routine, D, e)
    worst = routine.fit().max_residual_mm
    strict = CalibrationRoutine(
        "ana", "webxr", CalibrationRoutineConfig(0.1, 0.2, 5, max_residual_mm=factor * worst)
    )
    run_routine(strict, D, e)
    assert strict.fit().accepted is accepted


def test_an_untracked_hand_holds_the_pose_and_says_so():
    D, e = distortion(6)
    routine = CalibrationRoutine("ana", "webxr", FAST)
    prompts = run_routine(routine, D, e, untracked_until_s=1.0)
    assert any("waiting for the left hand to be tracked" in p for p in prompts)
    assert routine.fit().accepted


def test_fit_before_the_last_pose_names_the_pose():
    routine = CalibrationRoutine("ana", "webxr", FAST)
    with pytest.raises(CalibrationError, match="'flat'"):
        routine.fit()


def test_the_operator_file_round_trips_with_its_hash_and_version(tmp_path):
    D, e = distortion(7)
    routine = CalibrationRoutine("ana", "webxr", FAST)
    run_routine(routine, D, e)
    saved = save_operator_calibration("ana", routine.fit().hands, "webxr", tmp_path)
    assert saved.path == tmp_path / "ana.json" and len(saved.sha256) == 64
    loaded = load_operator_calibration("ana", tmp_path)
    assert loaded.sha256 == saved.sha256 and loaded.version == 1 and loaded.source == "webxr"
    for side in joints.SIDES:
        assert np.array_equal(loaded.hands[side].A, routine.fit().hands[side].A)
    assert loaded.provenance() == {
        "operator_calibration": "ana",
        "operator_calibration_sha256": saved.sha256,
        "operator_calibration_version": "1",
        "operator_calibration_source": "webxr",
    }
    data = json.loads(saved.path.read_text())
    data["version"] = 2
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(CalibrationFileError, match="version 2 is not supported; supported versions: 1"):
        read_operator_calibration(tmp_path / "bad.json")


def test_a_missing_operator_names_the_known_ones_and_nominal_is_only_on_request(tmp_path):
    D, e = distortion(8)
    routine = CalibrationRoutine("bo", "webxr", FAST)
    run_routine(routine, D, e)
    save_operator_calibration("bo", routine.fit().hands, "webxr", tmp_path)
    with pytest.raises(CalibrationFileError, match="known operators: bo; run `spd calibrate --operator ana`"):
        load_operator_calibration("ana", tmp_path)
    nominal = load_operator_calibration(NOMINAL_OPERATOR, tmp_path)
    assert nominal.sha256 == "nominal" and np.array_equal(
        nominal.hands["left"].A, nominal_calibration("left").A
    )


def test_the_operators_directory_defaults_to_home_and_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.delenv(OPERATORS_DIR_ENV, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert operators_dir() == tmp_path / "home" / ".spd" / "operators"
    monkeypatch.setenv(OPERATORS_DIR_ENV, str(tmp_path / "ops"))
    assert operators_dir() == tmp_path / "ops" and operators_dir(tmp_path / "x") == tmp_path / "x"
