"""`spd serve`'s policy server answers a plain openpi-style client: websockets + msgpack, numpy arrays as
openpi's msgpack_numpy encodes them (the encoder below is written out here, independent of spd_apps)."""

from __future__ import annotations

import threading
import urllib.error
import urllib.request

import msgpack
import numpy as np
import pytest

from spd_apps.policy_runtime import NormArrays, PolicyRuntime
from spd_apps.policy_server import PolicyServer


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
def server():
    import torch

    from spd_apps.policy_data import small_policy_config
    from spd_policy.model import Policy

    torch.manual_seed(0)
    model = Policy(small_policy_config())
    z, o = np.zeros(56), np.ones(56)
    norm = NormArrays(z, o, z, o)
    srv = PolicyServer(lambda: PolicyRuntime(model, norm, checkpoint="untrained"), "127.0.0.1", 0, token=None)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    assert srv.ready.wait(30)
    yield srv
    srv.stop()
    thread.join(10)


def test_healthz_answers_ok_over_http(server):
    with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/healthz", timeout=10) as r:
        assert r.status == 200
        assert r.read().strip() == b"OK"


def test_openpi_client_gets_metadata_then_an_action_chunk_on_image_steps(server):
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{server.port}", max_size=None, compression=None) as ws:
        meta = msgpack.unpackb(ws.recv(timeout=30), object_hook=openpi_unpack)
        assert meta["action_dim"] == 56 and meta["image_every_steps"] == 8
        assert meta["cameras"] == ["top", "left_wrist", "right_wrist"] and meta["image_hw"] == [168, 224]
        rng = np.random.default_rng(0)
        q = rng.normal(0, 0.1, 56).astype(np.float32)
        images = rng.integers(0, 255, (3, 168, 224, 3), dtype=np.uint8)
        obs = {
            "proprio": q,
            "prev_action": q,
            "timestamp_s": np.float64(0.0),
            "images": images,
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


def test_a_missing_image_on_an_image_step_is_reported_as_text_and_closes(server):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    with connect(f"ws://127.0.0.1:{server.port}", max_size=None) as ws:
        ws.recv(timeout=30)
        q = np.zeros(56, np.float32)
        ws.send(msgpack.packb({"proprio": q, "prev_action": q, "timestamp_s": 0.0}, default=openpi_pack))
        msg = ws.recv(timeout=30)
        assert isinstance(msg, str) and "image step" in msg
        with pytest.raises(ConnectionClosed):
            ws.recv(timeout=30)


def test_a_server_with_a_token_refuses_clients_without_it():
    import torch
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    from spd_apps.policy_data import small_policy_config
    from spd_policy.model import Policy

    torch.manual_seed(0)
    model = Policy(small_policy_config())
    z, o = np.zeros(56), np.ones(56)
    srv = PolicyServer(lambda: PolicyRuntime(model, NormArrays(z, o, z, o)), "127.0.0.1", 0, token="s3cret")
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    assert srv.ready.wait(30)
    try:
        with pytest.raises(InvalidStatus):
            connect(f"ws://127.0.0.1:{srv.port}")
        with connect(
            f"ws://127.0.0.1:{srv.port}", additional_headers={"Authorization": "Bearer s3cret"}
        ) as ws:
            meta = msgpack.unpackb(ws.recv(timeout=30), object_hook=openpi_unpack)
            assert meta["action_dim"] == 56
        with urllib.request.urlopen(f"http://127.0.0.1:{srv.port}/healthz", timeout=10) as r:
            assert r.status == 200
    finally:
        srv.stop()
        t.join(10)
