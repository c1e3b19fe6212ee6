import numpy as np
import pytest

from spd_hw._errors import BackendUnavailable, UnknownNameError
from spd_hw._glove import make_glove
from spd_hw._operator_replay import synthetic_operator_stream, write_operator_stream


def test_glove_replay_gives_the_recorded_keypoints(tmp_path):
    s = synthetic_operator_stream(1.0)
    s.keypoints_m[:] = np.arange(2 * 25 * 3).reshape(2, 25, 3) * 1e-3
    write_operator_stream(tmp_path / "operator.h5", s)
    glove = make_glove("replay", path=str(tmp_path / "operator.h5"))
    kp = glove.read()
    assert kp.shape == (2, 25, 3)
    np.testing.assert_allclose(kp, s.keypoints_m[0])


def test_the_manus_sdk_seam_says_what_to_install():
    with pytest.raises(BackendUnavailable, match="Manus SDK"):
        make_glove("manus")
    with pytest.raises(UnknownNameError, match="replay"):
        make_glove("nope")
