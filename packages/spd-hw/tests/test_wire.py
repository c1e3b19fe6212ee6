import json

import numpy as np
import pytest
import zmq

from spd_hw import _wire as wire
from spd_hw._errors import MalformedMessage, SpdHwError


def _frames():
    return wire.encode(
        "command", 7, 123, {"q_rad": np.arange(56.0), "jpeg": np.arange(5, dtype=np.uint8), "s": np.int64(3)}
    )


def test_round_trip_preserves_topic_seq_time_dtype_shape_and_values():
    msg = wire.decode(_frames())
    assert (msg.topic, msg.seq, msg.t_ns) == ("command", 7, 123)
    np.testing.assert_array_equal(msg["q_rad"], np.arange(56.0))
    assert msg["jpeg"].dtype == np.uint8 and msg["jpeg"].shape == (5,)
    assert msg["s"].shape == () and int(msg["s"]) == 3


def test_decode_returns_views_into_the_payload_without_copying():
    frames = _frames()
    payload = bytearray(frames[2])
    msg = wire.decode([frames[0], frames[1], payload])
    q = msg["q_rad"]
    assert not q.flags.owndata
    np.frombuffer(payload, np.float64, count=1)[0] = 42.0  # write through the payload buffer
    assert q[0] == 42.0


def test_decode_of_zmq_frames_received_without_copy_is_zero_copy(tmp_path):
    ctx = zmq.Context()
    a, b = ctx.socket(zmq.PAIR), ctx.socket(zmq.PAIR)
    a.bind(f"ipc://{tmp_path}/p.ipc")
    b.connect(f"ipc://{tmp_path}/p.ipc")
    big = np.random.default_rng(0).integers(0, 255, 200_000, dtype=np.uint8)  # above zmq's copy threshold
    a.send_multipart(wire.encode("cam_top", 0, 1, {"jpeg": big}))
    frames = b.recv_multipart(copy=False)
    msg = wire.decode(frames)
    np.testing.assert_array_equal(msg["jpeg"], big)
    assert np.shares_memory(msg["jpeg"], np.frombuffer(frames[2].buffer, np.uint8))
    a.close(0), b.close(0), ctx.term()


def _with_header(mutate):
    topic, header, payload = _frames()
    h = json.loads(header)
    mutate(h)
    return [topic, json.dumps(h).encode(), payload]


def _bad(reason, frames):
    with pytest.raises(MalformedMessage) as e:
        wire.decode(frames)
    assert e.value.reason == reason
    assert isinstance(e.value, SpdHwError)
    return e.value


def test_malformed_messages_are_rejected_with_their_reason():
    t, h, p = _frames()
    _bad("frame_count", [t, h])
    _bad("bad_json", [t, b"{not json", p])
    _bad("bad_header", [t, b"[1, 2]", p])
    _bad("missing_field", _with_header(lambda h: h.pop("seq")))
    _bad("missing_field", _with_header(lambda h: h["fields"][0].pop("offset")))
    _bad("unsupported_version", _with_header(lambda h: h.update(v=2)))
    _bad("topic_mismatch", [b"other", h, p])
    _bad("unknown_dtype", _with_header(lambda h: h["fields"][0].update(dtype="object")))
    _bad("unknown_dtype", _with_header(lambda h: h["fields"][0].update(dtype=">f8")))
    _bad("bad_shape", _with_header(lambda h: h["fields"][0].update(shape=[-1])))
    _bad("byte_length", _with_header(lambda h: h["fields"][0].update(shape=[100])))
    _bad("byte_length", _with_header(lambda h: h["fields"][0].update(shape=[57])))  # overlaps the next field
    _bad("byte_length", [t, h, p[:100]])
    _bad("byte_length", _with_header(lambda h: h["fields"][0].update(offset=10**9)))
    _bad("bad_header", _with_header(lambda h: h.update(seq="x")))
    _bad("oversized", [t, h, b"\0" * (wire.MAX_PAYLOAD_BYTES + 1)])
    _bad("oversized", [t, b" " * (wire.MAX_HEADER_BYTES + 1), p])
    _bad("bad_json", [b"\xff\xfe", h, p])


def test_every_reject_reason_is_listed():
    for reason in ("frame_count", "bad_json", "byte_length", "unknown_dtype", "oversized", "schema"):
        assert reason in wire.REJECT_REASONS


def test_reject_counter_counts_reasons_and_logs(caplog):
    counter = wire.RejectCounter("test")
    for _ in range(3):
        counter.reject(MalformedMessage("bad_json", "x"))
    counter.reject(MalformedMessage("oversized", "y"))
    assert counter.counts == {"bad_json": 3, "oversized": 1}
    assert counter.total == 4
    assert "bad_json" in caplog.text


def test_encode_refuses_object_arrays():
    with pytest.raises(MalformedMessage):
        wire.encode("x", 0, 0, {"a": np.array([object()])})


def test_big_endian_arrays_are_sent_little_endian():
    msg = wire.decode(wire.encode("x", 0, 0, {"a": np.arange(3, dtype=">f8")}))
    assert msg["a"].dtype.str == "<f8"
    np.testing.assert_array_equal(msg["a"], [0, 1, 2])


def test_a_cached_layout_still_rejects_a_short_payload_and_decodes_fresh_values():
    t, h, p = wire.encode("cache", 0, 1, {"a": np.arange(8.0)})
    wire.decode([t, h, p])  # first decode validates and caches the layout
    with pytest.raises(MalformedMessage) as e:
        wire.decode([t, h, p[:16]])
    assert e.value.reason == "byte_length"
    t2, h2, p2 = wire.encode("cache", 1, 2, {"a": np.arange(8.0) + 1})
    np.testing.assert_array_equal(wire.decode([t2, h2, p2])["a"], np.arange(8.0) + 1)
    assert wire.decode([t2, h2, p2]).seq == 1
