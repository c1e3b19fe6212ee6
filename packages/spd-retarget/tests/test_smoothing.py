import numpy as np
import pytest

from spd_retarget import InvalidInputError
from spd_retarget._smoothing import PoseSmoother, SmoothingConfig

Q = np.array([1.0, 0.0, 0.0, 0.0])


def test_a_jump_over_8cm_is_interpolated_over_several_ticks():
    s = PoseSmoother(np.zeros(3), Q, SmoothingConfig(alpha=1.0, jump_ticks=10))
    target = np.array([0.3, 0.0, 0.0])
    steps = []
    prev = np.zeros(3)
    for _ in range(12):
        p, _ = s.update(target, Q)
        steps.append(np.linalg.norm(p - prev))
        prev = p
    assert np.allclose(prev, target)
    assert max(steps) <= 0.03 + 1e-12  # 30 cm over 10 ticks
    assert sum(st > 1e-9 for st in steps) == 10


def test_small_moves_are_exponentially_smoothed_and_alpha_one_passes_through():
    s = PoseSmoother(np.zeros(3), Q, SmoothingConfig(alpha=0.5))
    p, _ = s.update(np.array([0.04, 0, 0]), Q)
    assert np.allclose(p, [0.02, 0, 0])
    p, _ = s.update(np.array([0.04, 0, 0]), Q)
    assert np.allclose(p, [0.03, 0, 0])
    s1 = PoseSmoother(np.zeros(3), Q, SmoothingConfig(alpha=1.0))
    p, _ = s1.update(np.array([0.05, 0, 0]), Q)
    assert np.allclose(p, [0.05, 0, 0])


def test_smoothing_config_rejects_out_of_range_alpha():
    with pytest.raises(InvalidInputError, match="alpha"):
        SmoothingConfig(alpha=0.0)
