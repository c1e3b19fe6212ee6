"""The dishes operator script: the hook lift tips a plate up on its far edge (rubric `plate_racking`, stage 1)."""

from __future__ import annotations

import numpy as np
import pytest

from spd_vr._scripted.dishes import PlateView, fingers_down_frame, hook_tips, palm_down_frame

SEED = 1
"""A draw whose first hook lifts its plate (seeds 0-19: see apps/README)."""
FIRST_ATTEMPT_S = 14.0
"""Long enough for the first hook lift (approach, hook, arc) and not for a second one."""
TAKE_OUT_S = 6.0
"""`dishes_plate_dishes`: long enough for the first claw to lift its plate out of the rack, not to lay it."""


def test_the_first_hook_lift_raises_a_plate_and_records_a_valid_episode(tmp_path):
    from spd_data import read_sim_episode, validate_episode
    from spd_vr._scripted import run_scripted_episode

    result = run_scripted_episode("dishes_rack_dishes", SEED, tmp_path, max_duration_s=FIRST_ATTEMPT_S)
    assert result.stages_reached >= 1, result
    assert result.score >= 1
    summary = validate_episode(result.path)
    assert summary.kind == "sim"
    ep = read_sim_episode(result.path)
    assert ep.n_ticks == result.n_ticks
    assert np.asarray(ep.contact).any(axis=0).all()  # both hands touched the plate: the stop and the hook


def test_the_edge_claw_takes_a_plate_out_of_the_rack():
    from spd_vr._scripted import run_scripted_episode

    result = run_scripted_episode("dishes_plate_dishes", 0, None, max_duration_s=TAKE_OUT_S)
    assert result.stages_reached >= 1, result  # the first plate came up out of its slot


@pytest.mark.parametrize("inward", [(0.0, 1.0), (0.0, -1.0), (0.6, 0.8)])
def test_the_hook_frame_points_the_fingers_down_and_the_palm_inwards(inward):
    R = fingers_down_frame(np.array(inward))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(R[:2, 0], inward, atol=1e-12)
    tilted = fingers_down_frame(np.array(inward), tilt_rad=0.3)
    assert float(np.dot(tilted[:2, 2], inward)) < 0  # fingertips swing out, away from the plate ...
    assert tilted[2, 0] < 0  # ... and the palm turns down towards it


def test_the_stop_frame_is_palm_down_and_pitched_down():
    R = palm_down_frame(np.pi / 2, pitch_rad=0.7)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert R[2, 2] < 0 and R[1, 2] > 0  # fingers forward along +y and down


def test_hook_tips_mirror_and_open():
    right, left = hook_tips("right"), hook_tips("left", open_m=0.03, thumb_up_m=0.04)
    np.testing.assert_allclose(left[1:, 1], -right[1:, 1])
    np.testing.assert_allclose(left[1:, 0], right[1:, 0] - 0.03)
    assert left[0, 2] == pytest.approx(right[0, 2] - 0.04)


def test_the_rim_rises_from_the_well_edge():
    p = PlateView("plate_0", radius_m=0.1, well_radius_m=0.06, thickness_m=0.005, rim_angle_rad=0.25)
    assert p.rim_top_z_m(0.05) == pytest.approx(0.005)
    assert p.rim_top_z_m(0.1) == pytest.approx(0.005 + p.rim_rise_m)
    assert p.rim_rise_m == pytest.approx(0.04 * np.tan(0.25))
