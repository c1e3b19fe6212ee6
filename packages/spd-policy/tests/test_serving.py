"""The policy server answers a plain openpi-style client: websockets + msgpack, numpy arrays as openpi's
msgpack_numpy encodes them (the encoder below is written out here, independent of spd_policy._serving)."""

from __future__ import annotations

import threading
import urllib.request

import numpy as np
import pytest

pytest.importorskip("msgpack", reason="the policy server needs the serve extra: spd-policy[serve]")

import msgpack

from spd_policy._errors import InvalidInputError
from spd_policy._normalization import Normalization
from spd_policy._runtime import PolicyRuntime
from spd_policy._serving import PolicyServer, RemotePolicy, packb, unpackb

from .conftest import make_policy


def openpi_pack(obj):
    if isinstance(obj, np.ndarray):
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": obj.shape}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def openpi_unpack(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=obj[b"shape"])
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


@pytest.fixture(scope="module")
def runtime():
    from spd_policy._model import PolicyConfig

    return PolicyRuntime(make_policy(PolicyConfig.tiny()), Normalization.identity(56), checkpoint="untrained")


def _start(server: PolicyServer) -> threading.Thread:
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    assert server.ready.wait(30)
    return thread


@pytest.fixture(scope="module")
def server(runtime):
    srv = PolicyServer(runtime.new_session, "127.0.0.1", 0, token=None)
    thread = _start(srv)
    yield srv
    srv.stop()
    thread.join(10)


def _images(cfg, rng):
    h, w = cfg.image_hw
    return rng.integers(0, 255, (cfg.n_cameras, h, w, 3), dtype=np.uint8)


def test_the_codec_is_openpis_wire_format_both_ways():
    obs = {"a": np.arange(6, dtype=np.float32).reshape(2, 3), "t": np.float64(0.5), "n": 3, "s": "x"}
    for wire in (packb(obs), msgpack.packb(obs, default=openpi_pack)):
        ours = unpackb(wire)
        theirs = msgpack.unpackb(wire, object_hook=openpi_unpack)
        for got in (ours, theirs):
            np.testing.assert_array_equal(got["a"], obs["a"])
            assert got["a"].dtype == np.float32 and got["t"] == np.float64(0.5) and got["n"] == 3
    with pytest.raises(InvalidInputError, match="unsupported dtype"):  # a ValueError of spd_policy's
        packb({"c": np.zeros(2, np.complex64)})


def test_healthz_answers_ok_over_http(server):
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/healthz", timeout=10) as r:
        assert r.status == 200
        assert r.read().strip() == b"OK"


def test_openpi_client_gets_metadata_then_an_action_chunk_on_image_steps(server, runtime):
    from websockets.sync.client import connect

    cfg = runtime.cfg
    with connect(f"ws://127.0.0.1:{server.port}", max_size=None, compression=None) as ws:
        meta = msgpack.unpackb(ws.recv(timeout=30), object_hook=openpi_unpack)
        assert meta["action_dim"] == 56 and meta["image_every_steps"] == 8
        assert meta["cameras"] == ["top", "left_wrist", "right_wrist"]
        assert meta["image_hw"] == list(cfg.image_hw)
        rng = np.random.default_rng(0)
        q = rng.normal(0, 0.1, 56).astype(np.float32)
        obs = {
            "proprio": q,
            "prev_action": q,
            "timestamp_s": np.float64(0.0),
            "images": _images(cfg, rng),
            "reset": True,
        }
        ws.send(msgpack.packb(obs, default=openpi_pack))
        reply = msgpack.unpackb(ws.recv(timeout=60), object_hook=openpi_unpack)
        actions = reply["actions"]
        assert actions.shape == (8, 56) and actions.dtype == np.float32
        assert np.all(np.isfinite(actions))
        assert reply["next_is_image_step"] is False
        assert reply["server_timing"]["infer_ms"] > 0
        # A step between images carries no images and returns an empty chunk.
        obs = {"proprio": q, "prev_action": actions[0], "timestamp_s": 1 / 30}
        ws.send(msgpack.packb(obs, default=openpi_pack))
        reply = msgpack.unpackb(ws.recv(timeout=60), object_hook=openpi_unpack)
        assert reply["actions"].shape == (0, 56)


def test_the_client_gets_the_actions_of_a_local_session_with_the_same_seed(server, runtime):
    local = runtime.new_session()
    remote = RemotePolicy(f"ws://127.0.0.1:{server.port}")
    try:
        assert remote.metadata()["execute_steps"] == runtime.cfg.execute_steps
        local.reset()
        remote.reset()
        rng = np.random.default_rng(1)
        for k in range(10):
            assert remote.is_image_step() == local.is_image_step()
            images = _images(runtime.cfg, rng) if local.is_image_step() else None
            q = rng.normal(0, 0.1, 56).astype(np.float32)
            a_local = local.step(q, q, k / 30, images)
            a_remote = remote.step(q, q, k / 30, images)
            assert (a_local is None) == (a_remote is None)
            if a_local is not None:  # float32 on the wire
                np.testing.assert_allclose(a_remote, a_local.astype(np.float32), rtol=0, atol=0)
    finally:
        remote.close()


def test_a_missing_image_on_an_image_step_is_rejected_as_text_and_the_connection_keeps_serving(server):
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{server.port}", max_size=None) as ws:
        meta = msgpack.unpackb(ws.recv(timeout=30), object_hook=openpi_unpack)
        q = np.zeros(56, np.float32)
        ws.send(msgpack.packb({"proprio": q, "prev_action": q, "timestamp_s": 0.0}, default=openpi_pack))
        msg = ws.recv(timeout=30)
        assert isinstance(msg, str) and "image_step" in msg and "images are required" in msg
        ws.send(
            msgpack.packb(
                {
                    "proprio": q,
                    "prev_action": q,
                    "timestamp_s": 0.0,
                    "reset": True,
                    "images": np.zeros((3, *meta["image_hw"], 3), np.uint8),
                },
                default=openpi_pack,
            )
        )
        reply = msgpack.unpackb(ws.recv(timeout=60), object_hook=openpi_unpack)
        assert reply["actions"].shape == (8, 56)


def test_a_server_with_a_token_refuses_clients_without_it(runtime):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    srv = PolicyServer(runtime.new_session, "127.0.0.1", 0, token="s3cret")
    t = _start(srv)
    try:
        with pytest.raises(InvalidStatus):
            connect(f"ws://127.0.0.1:{srv.port}")
        remote = RemotePolicy(f"ws://127.0.0.1:{srv.port}", token="s3cret")
        assert remote.metadata()["action_dim"] == 56
        remote.close()
        with urllib.request.urlopen(f"http://127.0.0.1:{srv.port}/healthz", timeout=10) as r:
            assert r.status == 200
    finally:
        srv.stop()
        t.join(10)


def test_the_client_raises_policy_server_error_with_the_servers_message(server):
    from spd_policy._errors import PolicyServerError, SpdPolicyError

    remote = RemotePolicy(f"ws://127.0.0.1:{server.port}")
    try:
        q = np.zeros(56)
        with pytest.raises(PolicyServerError, match="image step") as info:
            remote.step(q, q, 0.0, None)  # step 0 is an image step: the server answers with an error
        assert isinstance(info.value, SpdPolicyError)
    finally:
        remote.close()
