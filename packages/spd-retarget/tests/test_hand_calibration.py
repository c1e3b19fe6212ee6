import json

import numpy as np
import pytest

from spd_retarget import CalibrationError, CalibrationFileError
from spd_retarget._hand_calibration import (
    calibration_path,
    calibration_samples_from_keypoints,
    fit_calibration,
    load_calibration,
    save_calibration,
)
from spd_retarget._keypoints import FINGERTIP_KEYPOINTS
from spd_retarget._quaternion import mat_from_wxyz, random_wxyz
from spd_retarget._reference_poses import robot_reference_fingertips
from spd_retarget._synthetic_hand import CALIBRATION_POSES, palm_to_world, pose_keypoints_palm


def _known_map(rng):
    A = np.array([np.eye(3) * rng.uniform(0.9, 1.2) + rng.normal(scale=0.08, size=(3, 3)) for _ in range(5)])
    b = rng.normal(scale=0.01, size=(5, 3))
    return A, b


def _noisy_keypoint_frames(side, A, b, robot_tips, rng, frames_per_pose=30, noise_m=0.001):
    """Operator keypoints whose palm-frame fingertips map exactly through (A, b) onto the robot targets."""
    out = {}
    for pose in CALIBRATION_POSES:
        k_palm = pose_keypoints_palm(pose, side)
        tips_op = np.array([np.linalg.solve(A[d], robot_tips[pose][d] - b[d]) for d in range(5)])
        k_palm[list(FINGERTIP_KEYPOINTS)] = tips_op
        frames = []
        for _ in range(frames_per_pose):
            R = mat_from_wxyz(random_wxyz(rng))
            k_world = palm_to_world(k_palm, rng.normal(scale=0.3, size=3), R)
            frames.append(k_world + rng.normal(scale=noise_m, size=k_world.shape))
        out[pose] = frames
    return out


@pytest.mark.parametrize("side", ["left", "right"])
def test_calibration_recovers_a_known_affine_map_from_noisy_synthetic_keypoints(side):
    rng = np.random.default_rng(7)
    A, b = _known_map(rng)
    robot_tips = robot_reference_fingertips(side)
    frames = _noisy_keypoint_frames(side, A, b, robot_tips, rng)
    samples = calibration_samples_from_keypoints(frames, side)
    cal = fit_calibration(samples, robot_tips, side, operator="alice", ridge=0.0)
    # Predictions on fresh noiseless operator points agree with the true map to < 3 mm. The 1 mm keypoint
    # noise also tilts the palm frame (wrist and knuckles are noisy too), which the 20 cm lever amplifies.
    for pose in CALIBRATION_POSES:
        tips_op = np.array([np.linalg.solve(A[d], robot_tips[pose][d] - b[d]) for d in range(5)])
        assert np.abs(cal.apply(tips_op) - robot_tips[pose]).max() < 3e-3
    # ... and everywhere in between the poses (random convex combinations of the calibration fingertips).
    X = np.array(
        [[np.linalg.solve(A[d], robot_tips[p][d] - b[d]) for d in range(5)] for p in CALIBRATION_POSES]
    )
    for w in rng.dirichlet(np.ones(len(CALIBRATION_POSES)), size=50):
        x = np.einsum("p,pdi->di", w, X)
        truth = np.einsum("dij,dj->di", A, x) + b
        assert np.abs(cal.apply(x) - truth).max() < 3e-3
    # noise of 1 mm per coordinate on every keypoint: residual is of that order, reported in mm
    assert np.all(cal.residual_mm > 0.3) and np.all(cal.residual_mm < 5.0), cal.residual_mm
    assert cal.num_samples == 30 * len(CALIBRATION_POSES)


def test_noise_free_keypoints_give_an_exact_fit_with_zero_residual():
    rng = np.random.default_rng(8)
    A, b = _known_map(rng)
    robot_tips = robot_reference_fingertips("right")
    frames = _noisy_keypoint_frames("right", A, b, robot_tips, rng, frames_per_pose=2, noise_m=0.0)
    cal = fit_calibration(calibration_samples_from_keypoints(frames, "right"), robot_tips, "right", ridge=0.0)
    assert np.allclose(cal.A, A, atol=1e-6) and np.allclose(cal.b, b, atol=1e-7)
    assert np.all(cal.residual_mm < 1e-3)


def test_missing_poses_are_named():
    tips = robot_reference_fingertips("right")
    samples = {p: tips[p][None] for p in CALIBRATION_POSES if p not in ("fist", "spread")}
    with pytest.raises(CalibrationError, match="fist, spread"):
        fit_calibration(samples, tips, "right")


def test_calibration_file_round_trips_and_rejects_other_versions(tmp_path):
    rng = np.random.default_rng(9)
    A, b = _known_map(rng)
    tips = robot_reference_fingertips("left")
    cal = fit_calibration(
        calibration_samples_from_keypoints(_noisy_keypoint_frames("left", A, b, tips, rng, 3), "left"),
        tips,
        "left",
        operator="bob",
    )
    path = save_calibration(cal, calibration_path(tmp_path, "bob", "left"))
    assert path.name == "bob_left_hand.json"
    loaded = load_calibration(path)
    assert loaded.operator == "bob" and loaded.side == "left"
    assert np.array_equal(loaded.A, cal.A) and np.array_equal(loaded.b, cal.b)
    assert np.array_equal(loaded.residual_mm, cal.residual_mm)
    data = json.loads(path.read_text())
    data["version"] = 99
    path.write_text(json.dumps(data))
    with pytest.raises(CalibrationFileError, match="version 99 is not supported; supported versions: 1"):
        load_calibration(path)
    path.write_text("{}")
    with pytest.raises(CalibrationFileError, match="not a"):
        load_calibration(path)
    with pytest.raises(CalibrationFileError, match="no calibration file"):
        load_calibration(tmp_path / "nobody_left_hand.json")


def test_recorder_collects_poses_refuses_invalid_frames_and_fits():
    from spd_retarget import CalibrationRecorder

    rng = np.random.default_rng(10)
    rec = CalibrationRecorder("right", "carol", min_frames_per_pose=3)
    assert rec.missing_poses == CALIBRATION_POSES
    bad = pose_keypoints_palm("flat", "right")
    bad[0] = np.nan
    assert not rec.add("flat", bad) and rec.rejected_frames == 1
    for pose in CALIBRATION_POSES[:-1]:
        for _ in range(3):
            k = palm_to_world(
                pose_keypoints_palm(pose, "right"), rng.normal(size=3), mat_from_wxyz(random_wxyz(rng))
            )
            assert rec.add(pose, k)
    with pytest.raises(CalibrationError, match="spread"):
        rec.fit()
    for _ in range(3):
        rec.add("spread", pose_keypoints_palm("spread", "right"))
    cal = rec.fit()
    assert cal.operator == "carol" and cal.num_samples == 3 * len(CALIBRATION_POSES)
