import numpy as np
import pytest

from spd_hw import _messages as messages
from spd_hw import _wire as wire
from spd_hw._errors import MalformedMessage


def test_joint_command_round_trips_through_the_wire():
    cmd = messages.JointCommand(q_rad=np.linspace(0, 1, 56))
    msg = wire.decode(wire.encode(cmd.TOPIC, 0, 1, cmd.to_fields()))
    np.testing.assert_array_equal(messages.JointCommand.from_message(msg).q_rad, cmd.q_rad)


def test_a_message_with_the_wrong_shape_fails_the_schema():
    msg = wire.decode(wire.encode("command", 0, 1, {"q_rad": np.zeros(55)}))
    with pytest.raises(MalformedMessage) as e:
        messages.JointCommand.from_message(msg)
    assert e.value.reason == "schema"


def test_optional_fields_may_be_absent():
    frame = messages.OperatorFrame(np.zeros((2, 3)), np.zeros((2, 4)), np.zeros((2, 25, 3)), np.bool_(True))
    msg = wire.decode(wire.encode("operator", 0, 1, frame.to_fields()))
    assert messages.OperatorFrame.from_message(msg).q_target_rad is None


def test_camera_frames_accept_any_jpeg_length():
    f = messages.CameraFrame(jpeg=np.arange(17, dtype=np.uint8), capture_t_ns=np.int64(5))
    msg = wire.decode(wire.encode("cam_top", 0, 1, f.to_fields()))
    assert messages.CameraFrame.from_message(msg).jpeg.shape == (17,)
