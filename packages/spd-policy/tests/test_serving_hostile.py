"""The policy server under hostile clients: every malformed, oversized or out-of-order frame is rejected and
counted, the connection and the server keep serving a good client, and nothing a client declares (an array
shape, a msgpack length) is allocated beyond the bytes it sent."""

from __future__ import annotations

import resource
import struct
import threading

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

pytest.importorskip("msgpack", reason="the policy server needs the serve extra: spd-policy[serve]")

import msgpack

from spd_policy._normalization import Normalization
from spd_policy._runtime import PolicyRuntime
from spd_policy._serving import MAX_FRAME_BYTES, REJECT_REASONS, PolicyServer, packb, unpackb

from .conftest import make_policy


@pytest.fixture(scope="module")
def server():
    from spd_policy._model import PolicyConfig

    runtime = PolicyRuntime(
        make_policy(PolicyConfig.tiny()), Normalization.identity(56), checkpoint="untrained"
    )
    srv = PolicyServer(runtime.new_session, "127.0.0.1", 0)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    assert srv.ready.wait(30)
    yield srv
    srv.stop()
    thread.join(10)


def _connect(server):
    from websockets.sync.client import connect

    ws = connect(f"ws://127.0.0.1:{server.port}", max_size=None, compression=None)
    meta = unpackb(ws.recv(timeout=30))
    ws.image_shape = (len(meta["cameras"]), *meta["image_hw"], 3)
    return ws


def _good_step(ws, t_s: float, reset: bool = True) -> None:
    q = np.zeros(56, np.float32)
    ws.send(
        packb(
            {
                "proprio": q,
                "prev_action": q,
                "timestamp_s": t_s,
                "reset": reset,
                "images": np.zeros(ws.image_shape, np.uint8),
            }
        )
    )
    reply = ws.recv(timeout=60)
    assert not isinstance(reply, str), reply
    assert unpackb(reply)["actions"].shape == (8, 56)


def _array(shape, dtype="<f4", data=b""):
    return {b"__ndarray__": True, b"data": data, b"dtype": dtype, b"shape": shape}


_q = np.zeros(56, np.float32)
HOSTILE = {
    "text_frame": "{}",
    "bad_msgpack": b"\xc1\xff\x00",
    "bad_msgpack_declared_4gb_bin": b"\xc6\xff\xff\xff\xff" + b"x" * 10,
    "bad_msgpack_declared_huge_array": msgpack.packb({"proprio": _array([10**9, 10**9])}),
    "bad_msgpack_object_dtype": msgpack.packb({"proprio": _array([2], "|O", b"\0" * 16)}),
    "bad_msgpack_deep": b"\x91" * 100_000 + b"\xc0",
    "not_a_map": msgpack.packb([1, 2, 3]),
    "missing_key": msgpack.packb({"proprio": 1}),
    "bad_array": packb({"proprio": np.zeros(55, np.float32), "prev_action": _q, "timestamp_s": 1.0}),
    "non_finite": packb({"proprio": np.full(56, np.nan, np.float32), "prev_action": _q, "timestamp_s": 1.0}),
    "bad_array_images": packb(
        {
            "proprio": _q,
            "prev_action": _q,
            "timestamp_s": 9.0,
            "reset": True,
            "images": np.zeros((3, 7, 7, 3), np.uint8),
        }
    ),
    "image_step": packb({"proprio": _q, "prev_action": _q, "timestamp_s": 0.5, "reset": True}),
}


def test_every_hostile_frame_is_rejected_with_its_reason_and_the_connection_keeps_serving(server):
    ws = _connect(server)
    try:
        _good_step(ws, 0.0)
        before = dict(server.rejects)
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        for name, frame in HOSTILE.items():
            ws.send(frame)
            reply = ws.recv(timeout=30)
            reason = name.split("_declared")[0].split("_object")[0].split("_deep")[0].removesuffix("_images")
            assert isinstance(reply, str) and f"rejected ({reason})" in reply, (name, reply)
        # out of order: a timestamp that does not increase within the session
        q = np.zeros(56, np.float32)
        ws.send(packb({"proprio": q, "prev_action": q, "timestamp_s": -1.0}))
        assert "rejected (out_of_order)" in ws.recv(timeout=30)
        grew_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0
        assert grew_kb < 200_000, f"max RSS grew {grew_kb} kB on frames declaring GBs"
        counted = sum(server.rejects.values()) - sum(before.values())
        assert counted == len(HOSTILE) + 1
        assert set(server.rejects) <= set(REJECT_REASONS)
        _good_step(ws, 10.0)  # the same connection still serves
    finally:
        ws.close()


def test_an_oversized_frame_closes_only_its_connection_and_is_counted(server):
    from websockets.exceptions import ConnectionClosed

    good = _connect(server)
    bad = _connect(server)
    try:
        n0 = server.rejects.get("oversized", 0)
        bad.send(b"\x00" * (MAX_FRAME_BYTES + 1))
        with pytest.raises(ConnectionClosed):
            bad.recv(timeout=30)
        _good_step(good, 0.0)
        for _ in range(100):
            if server.rejects.get("oversized", 0) > n0:
                break
            threading.Event().wait(0.05)
        assert server.rejects.get("oversized", 0) == n0 + 1
    finally:
        good.close()
        bad.close()


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(st.binary(max_size=400) | st.builds(lambda b: b"\x86" + b, st.binary(max_size=200)))
def test_arbitrary_bytes_are_rejected_or_answered_never_a_dropped_connection(server, frame):
    ws = _connect(server)
    try:
        ws.send(frame)
        reply = ws.recv(timeout=30)
        assert isinstance(reply, str) and "rejected (" in reply
        _good_step(ws, 100.0)
    finally:
        ws.close()


def test_a_declared_length_above_the_frame_is_refused_by_the_decoder_without_allocating():
    frame = b"\xdd" + struct.pack(">I", 2**31) + b"\xc0"  # array32 claiming 2^31 items
    with pytest.raises(Exception) as e:
        unpackb(frame)
    assert "MemoryError" not in type(e.value).__name__
