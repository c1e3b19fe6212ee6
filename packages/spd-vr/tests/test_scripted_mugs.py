"""The scripted mug operator lifts the mug in a top claw, sets it down for the other hand, which lifts it in the
same claw (rubric `mug_hanging` stages 1-2) and tries to hang it (stage 3), and records it."""

from __future__ import annotations

import numpy as np
import pytest

from spd_vr._scripted.mugs import Claw, tips_shape


@pytest.fixture(scope="module")
def mug_episode(tmp_path_factory):
    from spd_vr._scripted import run_scripted_episode

    out = tmp_path_factory.mktemp("mugs")
    result = run_scripted_episode("mugs_hang_mug", seed=0, out_dir=out)
    return result, result.path


def test_the_mug_is_lifted_and_handed_over_by_the_rubric_and_records_a_valid_episode(mug_episode):
    from spd_data import read_sim_episode, validate_episode

    result, path = mug_episode
    assert result.max_score == 3
    assert result.stages_reached >= 2, result  # lifted, then handed over (seed 0 does not hang it)
    assert result.score >= 2, result
    validate_episode(path)
    ep = read_sim_episode(path)
    assert ep.complete and ep.n_ticks == result.n_ticks
    assert ep.task_sample["task"] == "mugs_hang_mug"
    assert ep.contact.any() and not ep.contact[0].any()
    left, right = ep.contact[:, 0], ep.contact[:, 1]
    left_alone, right_alone = left & ~right, right & ~left
    assert left_alone.any() and right_alone.any()  # each hand held the mug alone at some time
    giver_first = int(min(np.argmax(left_alone), np.argmax(right_alone)))
    taker_alone = right_alone if left_alone[giver_first] else left_alone
    assert taker_alone[giver_first:].sum() >= 60  # then the other hand alone, for at least 1 s (60 ticks)


def test_fingertip_shapes_reach_their_targets_through_the_nominal_calibration():
    from spd_retarget import FINGERTIP_KEYPOINTS, nominal_calibration

    targets = np.array(
        [[0.05, 0.02, 0.095], [0.05, 0.025, 0.16], [0.05, 0.0, 0.17], [0.05, -0.02, 0.16], [0.0, -0.04, 0.17]]
    )
    for side in ("left", "right"):
        kp = tips_shape(side, targets)
        cal = nominal_calibration(side)
        got = np.array([cal.A[d] @ kp[row] + cal.b[d] for d, row in enumerate(FINGERTIP_KEYPOINTS)])
        np.testing.assert_allclose(got, targets, atol=1e-9)


def test_claw_puts_the_fingers_on_the_far_wall_and_tucks_fingers_beside_the_mug():
    rim = np.array([0.3, 0.1, 0.09])
    f, lat = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    claw = Claw("right", 0.036, rim, f, lat, 0.0, finger_depth_m=0.04, thumb_depth_m=0.03)
    tips, used = claw.tips_world(squeeze_m=0.0)
    assert used.tolist() == [True, True, True, True, False]  # the pinky (4.3 cm out) is beside a 3.6 cm mug
    radial = np.linalg.norm((tips[used] - rim)[:, :2], axis=1)
    np.testing.assert_allclose(radial, 0.036, atol=1e-9)
    assert np.all((tips[1:4] - rim) @ f > 0) and (tips[0] - rim) @ f < 0  # fingers far, thumb near
    np.testing.assert_allclose(tips[1:4, 2], rim[2] - 0.04)
    squeezed, _ = claw.tips_world(squeeze_m=0.01)
    assert np.all(np.linalg.norm((squeezed[used] - rim)[:, :2], axis=1) < 0.036)


def test_hook_plans_square_the_handle_to_the_hook_and_keep_the_mug_off_the_pole():
    from spd_sim import tasks
    from spd_sim.assets import mugs as mug_assets
    from spd_vr._scripted.mugs import _handle_inside_m, _mug_view, hook_plans
    from spd_vr._scripted.operator import Operator

    scene, _ = tasks.reset_task("mugs_hang_mug", seed=0)
    op = Operator(scene, np.random.default_rng(0))
    mug = _mug_view(op)
    plans = hook_plans(op, mug, "left")
    assert plans
    assert [abs(p.turn_rad) for p in plans] == sorted(abs(p.turn_rad) for p in plans)
    p_tree, _ = op.body_pose(mug_assets.TREE_NAME)
    x_mid, _, _ = _handle_inside_m(op, mug)
    for plan in plans:
        along = plan.tip_m - plan.root_m
        along[2] = 0.0
        assert abs(plan.handle_dir @ along) < 1e-9 and abs(np.linalg.norm(plan.handle_dir) - 1) < 1e-9
        assert abs(plan.turn_rad) <= np.pi
        axis = plan.root_m + 0.6 * (plan.tip_m - plan.root_m) - plan.handle_dir * x_mid
        assert np.linalg.norm((axis - p_tree)[:2]) > mug.radius_m + mug_assets.POLE_RADIUS_M
    assert mug.radius_m < x_mid < mug.radius_m + mug.handle_reach_m
