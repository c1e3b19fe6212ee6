"""Shared fixtures: one Retargeter per session (its IK models take seconds to build), servers on free ports,
and a Python WebSocket client standing in for the headset."""

from __future__ import annotations

import json
import os
import time

import pytest

os.environ.setdefault("MENAGERIE_ROOT", "/work/shared/menagerie")

import contextlib

from spd_retarget import Retargeter
from spd_vr import Collection, CollectionConfig, ServerConfig, SimLoop, SimServer
from spd_vr._messages import MsgType, PosesMessage


@pytest.fixture(scope="session")
def retargeter() -> Retargeter:
    return Retargeter()


@pytest.fixture
def make_server(retargeter, tmp_path):
    """make_server(scene="jenga", record=True, start_sim=True, **server_config) -> a started SimServer."""
    servers: list[SimServer] = []

    def make(scene: str = "jenga", record: bool = True, start_sim: bool = True, task=None, **server_kw):
        collection = Collection(
            CollectionConfig(
                scene=scene, task=task, out_dir=tmp_path / "episodes" if record else None, seed=7
            )
        )
        sim = SimLoop(collection, retargeter)
        server = SimServer(sim, ServerConfig(port=0, **server_kw))
        server.start(start_sim=start_sim)
        servers.append(server)
        return server

    yield make
    for s in servers:
        s.stop()


class Headset:
    """A websockets client standing in for the headset: reads the scene, meshes, poses, cues."""

    def __init__(self, url: str):
        from websockets.sync.client import connect

        self.ws = connect(url, compression=None, max_size=None, open_timeout=20)
        self.scene = None
        self.meshes: dict[int, bytes] = {}
        self.poses: list[PosesMessage] = []
        self.cues: list[dict] = []
        self.statuses: list[dict] = []

    def pump(self, seconds: float) -> None:
        """Read everything that arrives for `seconds`."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                msg = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            self._take(msg)

    def pump_until(self, predicate, timeout_s: float = 20.0) -> None:
        end = time.monotonic() + timeout_s
        while not predicate():
            left = end - time.monotonic()
            assert left > 0, "timed out waiting for the server"
            with contextlib.suppress(TimeoutError):
                self._take(self.ws.recv(timeout=left))

    def _take(self, msg) -> None:
        if isinstance(msg, str):
            obj = json.loads(msg)
            if obj["type"] == "scene":
                self.scene = obj
                self.meshes = {}
            elif obj["type"] == "cue":
                self.cues.append(obj)
            elif obj["type"] == "status":
                self.statuses.append(obj)
        elif msg[0] == MsgType.MESH:
            self.meshes[int.from_bytes(msg[8:12], "little")] = msg
        elif msg[0] == MsgType.POSES:
            self.poses.append(PosesMessage.decode(msg))

    def send(self, data) -> None:
        self.ws.send(data)

    def close(self) -> None:
        self.ws.close()


@pytest.fixture
def headset():
    """headset(server, token=True) -> a connected `Headset` (closed after the test)."""
    opened: list[Headset] = []

    def connect(server: SimServer, token: bool | str = True) -> Headset:
        t = server.token if token is True else (token or "")
        h = Headset(f"ws://127.0.0.1:{server.port}/ws?token={t}")
        opened.append(h)
        return h

    yield connect
    for h in opened:
        with contextlib.suppress(Exception):
            h.close()


@pytest.fixture(scope="session")
def jenga_episode(tmp_path_factory):
    """(TrialResult, path) of the scripted operator's Jenga push, seed 0, recorded through SimEpisodeWriter."""
    from spd_vr._scripted import run_scripted_episode

    out = tmp_path_factory.mktemp("scripted")
    result = run_scripted_episode("jenga_tower_extract", 0, out)
    return result, result.path
