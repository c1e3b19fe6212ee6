import numpy as np
import pytest

from spd_hw._errors import BackendUnavailable, UnknownNameError
from spd_hw._hand import SimHandBackend, make_hand_backend
from spd_sim import joints


def test_sim_hand_tracks_position_targets():
    hand = SimHandBackend("right")
    lim = joints.JOINT_LIMITS_RAD[joints.RIGHT_HAND]
    target = lim[:, 0] + 0.4 * (lim[:, 1] - lim[:, 0])
    hand.set_targets(target)
    for _ in range(120):
        hand.advance(1 / 120)
    assert np.abs(hand.read_q() - target).max() < 0.1


def test_the_vendor_sdk_backend_says_what_to_install():
    with pytest.raises(BackendUnavailable, match="Sharpa Wave vendor SDK"):
        make_hand_backend("sharpa_sdk", "left")


def test_unknown_backends_list_the_valid_ones():
    with pytest.raises(UnknownNameError, match="sharpa_sdk"):
        make_hand_backend("nope", "left")
