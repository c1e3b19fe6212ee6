"""Quest controller wrist poses from a WebXR page over a WebSocket, published as `wrist_pose` at 60 Hz.

The server binds 127.0.0.1 by default. Binding any other address needs a `token`: clients then connect to
`ws://host:port/?token=<token>`; without it the handshake is refused (HTTP 403). `GET /` serves a minimal
WebXR page that streams the controllers' grip poses.

Client -> server, one JSON text message per XR frame (WebXR reference space `local-floor`: y up, -z forward,
metres; quaternions x-y-z-w):
    {"type": "poses", "left": {"p": [x, y, z], "q": [x, y, z, w]} | null, "right": ... | null}
Malformed messages are counted by reason (`rejects`) and ignored. A side whose last pose is older than
`pose_timeout_s` is published with `valid = false`.
"""

from __future__ import annotations

import asyncio
import dataclasses
import http
import ipaddress
import json
import logging
import threading
import time
from collections import Counter
from urllib.parse import parse_qs, urlparse

import numpy as np

from spd_hw._errors import ConfigError
from spd_hw._launcher import GraphConfig
from spd_hw._messages import WristPoses
from spd_hw._node import Node
from spd_hw._node_settings import WebxrSettings

_log = logging.getLogger(__name__)

PAGE = """<!doctype html><meta charset=utf-8><title>SPD WebXR wrists</title>
<button id=go>Enter VR</button><pre id=log></pre><script>
const ws = new WebSocket(location.href.replace(/^http/, 'ws'));
go.onclick = async () => {
  const s = await navigator.xr.requestSession('immersive-vr');
  const gl = document.createElement('canvas').getContext('webgl', {xrCompatible: true});
  s.updateRenderState({baseLayer: new XRWebGLLayer(s, gl)});
  const ref = await s.requestReferenceSpace('local-floor');
  const onFrame = (t, f) => {
    const out = {type: 'poses', left: null, right: null};
    for (const src of s.inputSources) {
      if (!src.gripSpace || !(src.handedness in out)) continue;
      const p = f.getPose(src.gripSpace, ref);
      if (!p) continue;
      const a = p.transform.position, o = p.transform.orientation;
      out[src.handedness] = {p: [a.x, a.y, a.z], q: [o.x, o.y, o.z, o.w]};
    }
    if (ws.readyState === 1) ws.send(JSON.stringify(out));
    s.requestAnimationFrame(onFrame);
  };
  s.requestAnimationFrame(onFrame);
};
</script>"""


@dataclasses.dataclass(frozen=True)
class WebXrConfig:
    host: str = "127.0.0.1"
    port: int = 8765
    token: str | None = None
    """Required when `host` is not a loopback address."""
    pose_timeout_s: float = 0.2

    def __post_init__(self) -> None:
        try:
            loopback = ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            loopback = self.host == "localhost"
        if not loopback and not self.token:
            raise ConfigError(f"WebXR server on non-loopback host {self.host!r} needs a per-session token")


class WebXrServer:
    """The WebSocket server on its own thread; `poses()` gives the latest `WristPoses`."""

    def __init__(self, config: WebXrConfig = WebXrConfig()):
        self.config = config
        self.rejects: Counter[str] = Counter()
        self._lock = threading.Lock()
        self._p = np.zeros((2, 3))
        self._q = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
        self._t_ns = np.zeros(2, np.int64)
        self.messages = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._run, name="webxr", daemon=True)
        self.port: int | None = None
        self._error: BaseException | None = None

    def start(self) -> WebXrServer:
        self._thread.start()
        self._ready.wait(10)
        if self._error is not None:
            raise ConfigError(
                f"WebXR server cannot listen on {self.config.host}:{self.config.port}: {self._error}"
            )
        return self

    def stop(self) -> None:
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._stop_event.set)
        self._thread.join(timeout=5)

    def _run(self) -> None:
        self._loop = asyncio.new_event_loop()
        try:
            self._loop.run_until_complete(self._serve())
        except BaseException as e:  # reported by start()
            self._error = e
            self._ready.set()

    async def _serve(self) -> None:
        from websockets.asyncio.server import serve

        self._stop_event = asyncio.Event()
        async with serve(
            self._handler, self.config.host, self.config.port, process_request=self._http
        ) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stop_event.wait()

    def _http(self, connection, request):
        query = parse_qs(urlparse(request.path).query)
        if self.config.token and query.get("token", [None])[0] != self.config.token:
            self.rejects["bad_token"] += 1
            return connection.respond(http.HTTPStatus.FORBIDDEN, "token required\n")
        if request.headers.get("Upgrade", "").lower() != "websocket":
            response = connection.respond(http.HTTPStatus.OK, PAGE)
            response.headers["Content-Type"] = "text/html; charset=utf-8"
            return response
        return None

    async def _handler(self, ws) -> None:
        async for raw in ws:
            self.handle(raw)

    def handle(self, raw: str | bytes) -> bool:
        """Apply one client message; False (and a counted reason) if malformed."""
        try:
            msg = json.loads(raw)
        except (json.JSONDecodeError, UnicodeDecodeError):
            self.rejects["bad_json"] += 1
            return False
        if not isinstance(msg, dict) or msg.get("type") != "poses":
            self.rejects["bad_type"] += 1
            return False
        now = time.monotonic_ns()
        updates = []
        for k, side in enumerate(("left", "right")):
            pose = msg.get(side)
            if pose is None:
                continue
            try:
                p = np.asarray(pose["p"], float)
                q = np.asarray(pose["q"], float)
            except (KeyError, TypeError, ValueError):
                self.rejects["bad_pose"] += 1
                return False
            if p.shape != (3,) or q.shape != (4,) or not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                self.rejects["bad_pose"] += 1
                return False
            n = np.linalg.norm(q)
            if n < 1e-6:
                self.rejects["bad_pose"] += 1
                return False
            updates.append((k, p, q / n))
        with self._lock:
            for k, p, q in updates:
                self._p[k], self._q[k], self._t_ns[k] = p, q, now
            self.messages += 1
        return True

    def poses(self) -> WristPoses:
        now = time.monotonic_ns()
        with self._lock:
            valid = (self._t_ns > 0) & (now - self._t_ns < self.config.pose_timeout_s * 1e9)
            return WristPoses(self._p.copy(), self._q.copy(), valid)


def run_webxr_node(name: str, settings: WebxrSettings, graph: GraphConfig) -> int:
    node = Node.for_process(name, graph.run_dir)
    server = WebXrServer(WebXrConfig(**settings.server)).start()
    _log.info("%s: WebXR page on http://%s:%s/", name, server.config.host, server.port)
    node.stats_hook = lambda: {"ws_messages": server.messages, "ws_rejects": dict(server.rejects)}
    try:
        node.spin(settings.rate_hz, lambda: node.publish_msg(server.poses()))
    finally:
        server.stop()
        node.close()
    return 0
