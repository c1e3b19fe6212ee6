"""The policy-command safety filter: joint-limit clip, then a per-joint speed limit (arms and hands apart)."""

from __future__ import annotations

import numpy as np
import pytest

from spd_hw import ConfigError, JointSpeedClamp
from spd_sim import joints


def test_speed_clamp_limits_each_joint_step():
    clamp = JointSpeedClamp(arm_rad_s=3.0, hand_rad_s=6.0)
    prev = np.zeros(joints.NUM_JOINTS)
    out = clamp.apply(np.full(joints.NUM_JOINTS, 1.0), prev, 1 / 30)
    assert np.allclose(out[joints.LEFT_ARM], 0.1) and np.allclose(out[joints.RIGHT_ARM], 0.1)
    assert np.allclose(out[joints.LEFT_HAND], 0.2) and np.allclose(out[joints.RIGHT_HAND], 0.2)
    small = np.full(joints.NUM_JOINTS, 0.01)
    assert np.array_equal(clamp.apply(small, prev, 1 / 30), small)
    assert np.allclose(clamp.apply(-np.ones(joints.NUM_JOINTS), prev, 1 / 30)[joints.LEFT_ARM], -0.1)


def test_safe_command_clips_into_the_joint_limits_before_the_speed_limit():
    lo, hi = joints.JOINT_LIMITS_RAD[:, 0], joints.JOINT_LIMITS_RAD[:, 1]
    clamp = JointSpeedClamp(arm_rad_s=2.0, hand_rad_s=6.0)
    prev = hi - 1e-3  # at the upper limits
    safe, n_clamped = clamp.safe_command(hi + 1.0, prev, 1 / 30)
    # far beyond the limits: clipped to them, a step of 1 mrad that the speed limit lets through
    np.testing.assert_allclose(safe, hi)
    assert n_clamped == 0
    safe, n_clamped = clamp.safe_command(lo - 1.0, prev, 1 / 30)
    step = clamp.limits_rad_s() / 30
    np.testing.assert_allclose(safe, np.maximum(prev - step, lo))
    assert np.all(safe >= lo) and n_clamped == int(np.count_nonzero(prev - step > lo + 1e-9))
    assert n_clamped > 0


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_a_speed_limit_must_be_positive(bad):
    with pytest.raises(ConfigError, match="arm_rad_s"):
        JointSpeedClamp(arm_rad_s=bad)


def test_a_non_finite_joint_holds_its_previous_command_and_counts():
    from hypothesis import given, settings
    from hypothesis import strategies as st

    from spd_hw._speed_clamp import JointSpeedClamp

    clamp = JointSpeedClamp()
    prev = np.zeros(56)

    @settings(max_examples=50, deadline=None)
    @given(
        st.lists(st.integers(0, 55), min_size=1, max_size=10, unique=True),
        st.sampled_from([np.nan, np.inf, -np.inf]),
    )
    def check(idx, value):
        a = np.full(56, 0.01)
        a[idx] = value
        safe, n = clamp.safe_command(a, prev, 1 / 30)
        assert np.all(np.isfinite(safe)) and np.all(safe[idx] == prev[idx]) and n >= len(idx)

    check()
