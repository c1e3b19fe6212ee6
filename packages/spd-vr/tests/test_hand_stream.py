"""Hand streams without a headset: synthetic, recorded (.npz round trip), and from world wrist poses."""

import numpy as np

from spd_retarget import SyntheticOperator, keypoints_in_palm, pose_keypoints_palm
from spd_vr._frames import WorldPlacement
from spd_vr._hand_stream import RecordedHandStream, message_from_wrists_world, synthetic_message
from spd_vr._messages import HandsMessage


def test_synthetic_frames_are_valid_wire_frames():
    msg = synthetic_message(SyntheticOperator(), 5, 1.3)
    back = HandsMessage.decode(msg.encode())
    assert back.seq == 5 and all(back.joints[s] is not None for s in ("left", "right"))


def test_recorded_stream_round_trips_through_npz(tmp_path):
    stream = RecordedHandStream.from_operator(SyntheticOperator(), duration_s=0.5)
    stream.save(tmp_path / "hands.npz")
    again = RecordedHandStream.load(tmp_path / "hands.npz")
    np.testing.assert_array_equal(again.joints, stream.joints)
    msg = again.message_at(1, 0.25)
    np.testing.assert_array_equal(msg.joints["right"], stream.joints[15, 1])


def test_wrist_poses_in_the_world_become_webxr_hands_with_the_same_palm_shape():
    palm = {s: pose_keypoints_palm("fist", s) for s in ("left", "right")}
    p_world = np.array([0.3, -0.2, 0.25])
    R = np.eye(3)
    msg = message_from_wrists_world(1, 0.0, {"right": (p_world, R)}, palm)
    assert msg.joints["left"] is None
    wrist_xr, _ = msg.wrist("right")
    np.testing.assert_allclose(WorldPlacement().xr_to_world(wrist_xr), p_world, atol=1e-6)
    # Re-expressed in the palm frame the retargeter computes, the hand is the same fist.
    np.testing.assert_allclose(keypoints_in_palm(msg.keypoints_m("right"), "right"), palm["right"], atol=1e-5)
