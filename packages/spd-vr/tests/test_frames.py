"""Frames: WebXR (y up, x-y-z-w) <-> MuJoCo world (z up, w-x-y-z), defined once in `spd_vr._frames`."""

import numpy as np

from spd_retarget import mat_from_wxyz, xyzw_to_wxyz
from spd_vr._frames import R_XR_WORLD, WorldPlacement


def test_axes_map_as_documented():
    # world +z (up) is XR +y; world +x (away from the bases) is XR -z (forward); world +y (robot left) is XR -x
    np.testing.assert_array_equal(R_XR_WORLD @ [0, 0, 1], [0, 1, 0])
    np.testing.assert_array_equal(R_XR_WORLD @ [1, 0, 0], [0, 0, -1])
    np.testing.assert_array_equal(R_XR_WORLD @ [0, 1, 0], [-1, 0, 0])
    assert np.isclose(np.linalg.det(R_XR_WORLD), 1.0)


def test_placement_round_trips_and_its_quaternion_is_the_same_rotation():
    p = WorldPlacement()
    pts = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_allclose(p.xr_to_world(p.world_to_xr(pts)), pts, atol=1e-12)
    np.testing.assert_allclose(p.world_to_xr(np.zeros(3)), p.origin_xr_m)
    R = mat_from_wxyz(xyzw_to_wxyz(np.array(p.quat_xr_world_xyzw())))
    np.testing.assert_allclose(R, R_XR_WORLD, atol=1e-12)
    assert p.world_to_xr(np.array([0.0, 0.0, -0.75]))[1] == 0.0  # the floor geom lands on the real floor
