import asyncio
import json
import time

import numpy as np
import pytest

from spd_hw._errors import ConfigError
from spd_hw._webxr import WebXrConfig, WebXrServer


def test_non_loopback_hosts_need_a_token():
    with pytest.raises(ConfigError, match="token"):
        WebXrConfig(host="0.0.0.0")
    WebXrConfig(host="0.0.0.0", token="s3cret")
    WebXrConfig(host="localhost")


def test_poses_sent_over_a_websocket_arrive_and_malformed_ones_are_counted():
    from websockets.asyncio.client import connect

    server = WebXrServer(WebXrConfig(port=0, pose_timeout_s=2.0)).start()
    try:

        async def client():
            async with connect(f"ws://127.0.0.1:{server.port}/") as ws:
                await ws.send("{nope")
                await ws.send(json.dumps({"type": "poses", "left": {"p": [1, 2], "q": [0, 0, 0, 1]}}))
                await ws.send(
                    json.dumps(
                        {"type": "poses", "left": {"p": [0.1, 1.2, -0.3], "q": [0, 0, 0, 2]}, "right": None}
                    )
                )
                await asyncio.sleep(0.1)

        asyncio.run(client())
        poses = server.poses()
        np.testing.assert_allclose(poses.wrist_pos_m[0], [0.1, 1.2, -0.3])
        np.testing.assert_allclose(poses.wrist_xyzw[0], [0, 0, 0, 1])  # normalised
        assert list(poses.valid) == [True, False]
        assert server.rejects == {"bad_json": 1, "bad_pose": 1}
        time.sleep(2.1)
        assert not server.poses().valid[0]  # stale after pose_timeout_s
    finally:
        server.stop()


def test_a_token_protected_server_refuses_clients_without_it():
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    server = WebXrServer(WebXrConfig(port=0, token="abc")).start()
    try:

        async def bad():
            async with connect(f"ws://127.0.0.1:{server.port}/"):
                pass

        with pytest.raises(InvalidStatus):
            asyncio.run(bad())

        async def good():
            async with connect(f"ws://127.0.0.1:{server.port}/?token=abc") as ws:
                await ws.send(json.dumps({"type": "poses", "right": {"p": [0, 0, 0], "q": [0, 0, 0, 1]}}))
                await asyncio.sleep(0.1)

        asyncio.run(good())
        assert server.messages == 1 and server.rejects["bad_token"] == 1
    finally:
        server.stop()
