import numpy as np

from spd_retarget._clutch import R_WORLD_WEBXR, WristClutch
from spd_retarget._quaternion import mat_from_wxyz, quat_angle_rad, random_wxyz, wxyz_from_mat


def _rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def test_engaged_translation_is_applied_in_the_world_frame_from_the_anchor():
    p0, q0 = np.array([0.2, -0.3, 0.3]), random_wxyz(np.random.default_rng(0))
    c = WristClutch(p0, q0)
    op_q = random_wxyz(np.random.default_rng(1))
    c.update(True, np.array([0.0, 1.0, 0.0]), op_q)
    p, _ = c.update(
        True, np.array([0.0, 1.1, -0.05]), op_q
    )  # operator: 10 cm up (XR +y), 5 cm forward (XR -z)
    assert np.allclose(p, p0 + np.array([0.05, 0.0, 0.10]), atol=1e-12)
    assert np.allclose(R_WORLD_WEBXR @ np.array([0, 1, 0]), [0, 0, 1])


def test_operator_rotation_about_a_world_axis_turns_the_target_about_the_same_axis():
    rng = np.random.default_rng(2)
    q_ee0 = random_wxyz(rng)
    c = WristClutch(np.zeros(3), q_ee0)
    q_op0 = random_wxyz(rng)
    c.update(True, np.zeros(3), q_op0)
    # operator turns 30 degrees about XR +y (up) -> target turns 30 degrees about world +z
    R_op = mat_from_wxyz(_rot([0, 1, 0], np.deg2rad(30))) @ mat_from_wxyz(q_op0)
    _, q = c.update(True, np.zeros(3), wxyz_from_mat(R_op))
    expected = mat_from_wxyz(_rot([0, 0, 1], np.deg2rad(30))) @ mat_from_wxyz(q_ee0)
    assert quat_angle_rad(q, wxyz_from_mat(expected)) < 1e-9
    # ... and the delta expressed in the EE frame is the conjugated world delta
    dR_ee = mat_from_wxyz(q_ee0).T @ mat_from_wxyz(q)
    assert np.allclose(
        dR_ee, mat_from_wxyz(q_ee0).T @ mat_from_wxyz(_rot([0, 0, 1], np.deg2rad(30))) @ mat_from_wxyz(q_ee0)
    )


def test_clutch_never_jumps_across_engage_disengage_and_reengage():
    rng = np.random.default_rng(3)
    c = WristClutch(np.array([0.2, 0.3, 0.3]), random_wxyz(rng))
    p_op, q_op = np.zeros(3), random_wxyz(rng)
    prev_p, prev_q = c.target
    pedal = [False] * 5 + [True] * 40 + [False] * 30 + [True] * 40 + [False] * 5 + [True] * 20
    for engaged in pedal:
        # the operator keeps moving (5 mm and ~0.6 deg per tick), also while disengaged (repositioning)
        p_op = p_op + rng.normal(scale=0.005 / np.sqrt(3), size=3)
        q_op = wxyz_from_mat(mat_from_wxyz(_rot(rng.normal(size=3), 0.01)) @ mat_from_wxyz(q_op))
        p, q = c.update(engaged, p_op, q_op)
        step = np.linalg.norm(p - prev_p)
        assert step < 0.02, step  # bounded by the operator's own per-tick motion (no jump at the edges)
        assert quat_angle_rad(q, prev_q) < 0.03
        if not engaged:
            assert np.array_equal(p, prev_p)  # disengaged: frozen
        prev_p, prev_q = p, q


def test_lost_tracking_holds_and_reanchors_without_a_jump():
    c = WristClutch(np.zeros(3), np.array([1.0, 0, 0, 0]))
    q = np.array([1.0, 0, 0, 0])
    c.update(True, np.zeros(3), q)
    p1, _ = c.update(True, np.array([0.0, 0.05, 0.0]), q)
    p_lost, _ = c.update(True, np.array([np.nan, 0, 0]), q)
    assert np.array_equal(p_lost, p1)
    p_none, _ = c.update(True, None, None)
    assert np.array_equal(p_none, p1)
    p_back, _ = c.update(True, np.array([0.5, 0.5, 0.5]), q)  # tracking returns far away: re-anchor, no jump
    assert np.array_equal(p_back, p1)
