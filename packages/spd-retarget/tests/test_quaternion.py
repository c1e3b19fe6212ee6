import numpy as np
import pytest

from spd_retarget import InvalidInputError
from spd_retarget._quaternion import (
    mat_from_wxyz,
    normalized_wxyz,
    quat_angle_rad,
    random_wxyz,
    slerp_wxyz,
    wxyz_from_mat,
    wxyz_to_xyzw,
    xyzw_to_wxyz,
)


def test_xyzw_and_wxyz_conversions_are_inverse_and_move_w():
    q_xyzw = np.array([0.1, 0.2, 0.3, 0.9])
    q_wxyz = xyzw_to_wxyz(q_xyzw)
    assert q_wxyz[0] == 0.9 and np.allclose(q_wxyz[1:], [0.1, 0.2, 0.3])
    assert np.allclose(wxyz_to_xyzw(q_wxyz), q_xyzw)


def test_matrix_round_trip_preserves_rotation():
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = random_wxyz(rng)
        assert quat_angle_rad(q, wxyz_from_mat(mat_from_wxyz(q))) < 1e-9


def test_slerp_hits_endpoints_and_halves_the_angle():
    rng = np.random.default_rng(1)
    a, b = random_wxyz(rng), random_wxyz(rng)
    assert quat_angle_rad(slerp_wxyz(a, b, 0.0), a) < 1e-9
    assert quat_angle_rad(slerp_wxyz(a, b, 1.0), b) < 1e-6
    half = slerp_wxyz(a, b, 0.5)
    assert abs(quat_angle_rad(a, half) - 0.5 * quat_angle_rad(a, b)) < 1e-6


def test_normalized_rejects_wrong_shape_and_zero_quaternion():
    with pytest.raises(InvalidInputError, match="shape"):
        normalized_wxyz(np.zeros(3))
    with pytest.raises(InvalidInputError, match="non-zero"):
        normalized_wxyz(np.zeros(4))
