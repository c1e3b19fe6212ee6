import numpy as np
import pytest

from spd_retarget import InvalidInputError, UnknownChoiceError
from spd_retarget._hand_ik import HandIK, HandIKConfig
from spd_retarget._hand_model import HandKinematics
from spd_sim import joints


def _reachable_targets(side, n, rng):
    lo, hi = joints.JOINT_LIMITS_RAD[joints.hand_slice(side)].T
    fk = HandKinematics(side)
    mid = 0.5 * (lo + hi)
    return [fk.fingertips_m(mid + rng.uniform(-0.35, 0.35) * (hi - lo)) for _ in range(n)]


@pytest.mark.parametrize("method", ["mink", "mocap"])
@pytest.mark.parametrize("side", ["left", "right"])
def test_fingertips_land_within_a_few_mm_of_reachable_targets(method, side):
    rng = np.random.default_rng(11)
    ik = HandIK(side, HandIKConfig(method=method))
    fk = HandKinematics(side)
    lo, hi = joints.JOINT_LIMITS_RAD[joints.hand_slice(side)].T
    for target in _reachable_targets(side, 4, rng):
        for _ in range(60):  # 1 s at 60 Hz from the previous pose
            q = ik.solve(target)
            assert np.all(q >= lo) and np.all(q <= hi)
        err = np.linalg.norm(fk.fingertips_m(q) - target, axis=1)
        assert err.max() < 3e-3, err


@pytest.mark.parametrize("method", ["mink", "mocap"])
def test_unreachable_targets_keep_joints_within_limits(method):
    ik = HandIK("right", HandIKConfig(method=method))
    lo, hi = joints.JOINT_LIMITS_RAD[joints.hand_slice("right")].T
    rng = np.random.default_rng(12)
    for _ in range(40):
        q = ik.solve(rng.normal(scale=0.3, size=(5, 3)))
        assert np.all(q >= lo) and np.all(q <= hi)


def test_mink_hand_respects_its_velocity_limit_every_tick():
    cfg = HandIKConfig(method="mink")
    ik = HandIK("right", cfg)
    prev = ik.q_hand_rad
    for target in _reachable_targets("right", 3, np.random.default_rng(13)):
        for _ in range(20):
            q = ik.solve(target)
            assert np.all(np.abs(q - prev) <= cfg.max_velocity_rad_s * cfg.dt_s + 1e-9)
            prev = q


def test_bad_method_and_target_shape_are_named():
    with pytest.raises(UnknownChoiceError, match="mink, mocap"):
        HandIK("right", HandIKConfig(method="optimise"))
    with pytest.raises(InvalidInputError, match=r"\(5, 3\)"):
        HandIK("right").solve(np.zeros((4, 3)))
