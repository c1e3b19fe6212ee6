"""HTTP + WebSocket on one port: serves the WebXR client, streams the scene, takes hand poses and pedal presses.

Routes (all GET; websockets' HTTP side speaks GET only):
    /                      the client page (`static/index.html`), /app.js etc.: the built client, no CDN
    /ws?token=T            the WebSocket (see `spd_vr._messages`); without the session token: view only
    /pedal/<action>?token=T  press a pedal button / run an action; JSON `{"cue", "text", "accepted"}`
    /status                JSON: collection status, tick timing, message counters (read-only, no token)

Threads: the asyncio loop runs on its own thread ("spd-vr-io"); the physics runs on `SimLoop`'s thread. The
sim thread hands each tick's POSES to the loop with `call_soon_threadsafe`; each connection keeps only the
latest pose frame, so a slow client drops frames instead of queueing them. Binds 127.0.0.1 unless told
otherwise; TLS (for LAN use, where WebXR needs HTTPS) with `tls_cert` + `tls_key`.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import dataclasses
import hmac
import json
import logging
import secrets
import ssl
import struct
import threading
import urllib.parse
from pathlib import Path

import numpy as np
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from spd_sim import served_url
from spd_vr._errors import InvalidConfigError, MessageRejected
from spd_vr._messages import (
    Cue,
    HandsMessage,
    decode_client_text,
    encode_text,
)
from spd_vr._sim_loop import SimLoop, TickOutput

_log = logging.getLogger(__name__)
STATIC_DIR = Path(__file__).resolve().parent / "static"
_CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".map": "application/json",
    ".css": "text/css",
    ".json": "application/json",
}
_LOOPBACK = ("127.0.0.1", "localhost", "::1")


@dataclasses.dataclass(frozen=True)
class ServerConfig:
    host: str = "127.0.0.1"
    """Interface to bind. Anything but loopback is LAN mode (use TLS: WebXR needs a secure context)."""
    port: int = 8765
    token: str | None = None
    """Session token that lets a connection drive the robot; None: a fresh random one per session."""
    tls_cert: Path | None = None
    tls_key: Path | None = None
    max_message_bytes: int = 65536
    """Larger client messages close the connection (a HANDS frame is 1444 bytes)."""


@dataclasses.dataclass(eq=False)
class _Client:
    ws: ServerConnection
    can_drive: bool
    wake: asyncio.Event = dataclasses.field(default_factory=asyncio.Event)
    texts: collections.deque = dataclasses.field(default_factory=lambda: collections.deque(maxlen=64))
    poses: bytes | None = None
    scene_gen: int = 0


class SimServer:
    """Serves one `SimLoop`. `start()` runs the I/O thread and the sim thread; `stop()` ends both."""

    def __init__(self, sim: SimLoop, config: ServerConfig = ServerConfig()):
        if (config.tls_cert is None) != (config.tls_key is None):
            raise InvalidConfigError("TLS needs both tls_cert and tls_key")
        self.sim = sim
        self.config = config
        self.token = config.token or secrets.token_urlsafe(16)
        self.rejected: collections.Counter[str] = collections.Counter()
        """Rejected client messages by reason (`spd_vr._messages.REJECT_REASONS`)."""
        self.hands_received = 0
        self.connections_total = 0
        self.last_status = sim.status()
        self._clients: set[_Client] = set()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Server | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._startup_error: BaseException | None = None
        self._stopped: asyncio.Event | None = None
        self.port = config.port

    # ------------------------------------------------------------------------------- lifecycle

    @property
    def lan(self) -> bool:
        return self.config.host not in _LOOPBACK

    @property
    def url(self) -> str:
        """The page URL with the session token (give it to the headset)."""
        scheme = "https" if self.config.tls_cert else "http"
        host = "localhost" if not self.lan else self.config.host  # localhost: a secure context for WebXR
        return f"{served_url(host, self.port, scheme)}/?token={self.token}"

    def start(self, start_sim: bool = True) -> None:
        self._thread = threading.Thread(target=self._run_loop, name="spd-vr-io", daemon=True)
        self._thread.start()
        self._ready.wait(timeout=30)
        if self._startup_error is not None:
            raise self._startup_error
        self.sim.on_tick = self._on_tick
        if start_sim:
            self.sim.start()

    def stop(self) -> None:
        self.sim.stop()
        if self._loop is not None and self._stopped is not None:
            self._loop.call_soon_threadsafe(self._stopped.set)
        if self._thread is not None:
            self._thread.join(timeout=10)

    def __enter__(self) -> SimServer:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _run_loop(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as e:  # surfaced by start()
            self._startup_error = e
            self._ready.set()

    async def _main(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._stopped = asyncio.Event()
        ssl_context = None
        if self.config.tls_cert is not None:
            ssl_context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
            ssl_context.load_cert_chain(self.config.tls_cert, self.config.tls_key)
        async with serve(
            self._handler,
            self.config.host,
            self.config.port,
            process_request=self._process_request,
            compression=None,
            max_size=self.config.max_message_bytes,
            ssl=ssl_context,
            server_header="spd-vr",
        ) as server:
            self._server = server
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stopped.wait()

    # ------------------------------------------------------------------------------------ HTTP

    def _check_token(self, query: dict[str, list[str]]) -> bool:
        given = (query.get("token") or [""])[0]
        return hmac.compare_digest(given.encode(), self.token.encode())

    async def _process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        url = urllib.parse.urlsplit(request.path)
        query = urllib.parse.parse_qs(url.query)
        path = url.path
        if path == "/ws":
            return None  # the WebSocket handshake (a plain GET gets websockets' 426)
        if path.startswith("/pedal/"):
            return await self._http_pedal(path.removeprefix("/pedal/"), query)
        if path == "/status":
            return _json_response(200, self.counters())
        name = "index.html" if path in ("/", "/index.html") else path.lstrip("/")
        files = {p.name: p for p in STATIC_DIR.iterdir() if p.is_file()} if STATIC_DIR.is_dir() else {}
        if name not in files:  # only the shipped files, by exact name: no path traversal
            return _text_response(404, f"not found: {path}")
        body = files[name].read_bytes()
        ctype = _CONTENT_TYPES.get(files[name].suffix, "application/octet-stream")
        return Response(200, "OK", Headers([("Content-Type", ctype), ("Cache-Control", "no-cache")]), body)

    async def _http_pedal(self, action: str, query: dict[str, list[str]]) -> Response:
        if not self._check_token(query):
            self.rejected["unauthorized"] += 1
            return _json_response(403, {"error": "a valid ?token= is required to press the pedal"})
        try:
            future = self.sim.submit_action(action)
        except MessageRejected as e:
            self.rejected[e.reason] += 1
            return _json_response(404, {"error": str(e)})
        outcome = await asyncio.wait_for(asyncio.wrap_future(future), timeout=10)
        return _json_response(200, dataclasses.asdict(outcome))

    def counters(self) -> dict:
        times = self.sim.tick_times_snapshot_ms()
        times = times if times.size else np.zeros(1)
        return {
            "status": dataclasses.asdict(self.last_status),
            "ticks": self.sim.tick_count,
            "ticks_late": self.sim.ticks_late,
            "tick_ms_p50": float(np.percentile(times, 50)),
            "tick_ms_p99": float(np.percentile(times, 99)),
            "hands_received": self.hands_received,
            "hand_seq_applied": self.sim.hand_seq_applied,
            "input_source": self.sim.active_source,
            "input_preferred": self.sim.preferred_source,
            "rejected": dict(self.rejected),
            "clients": len(self._clients),
            "connections_total": self.connections_total,
        }

    # ------------------------------------------------------------------------------- WebSocket

    async def _handler(self, ws: ServerConnection) -> None:
        query = urllib.parse.parse_qs(urllib.parse.urlsplit(ws.request.path).query)
        client = _Client(ws, can_drive=self._check_token(query))
        self._clients.add(client)
        self.connections_total += 1
        if not client.can_drive:
            client.texts.append(
                encode_text(Cue("view_only", "View only: open the URL with the session token"))
            )
        client.wake.set()
        sender = asyncio.create_task(self._sender(client))
        try:
            async for message in ws:
                self._on_message(client, message)
        except ConnectionClosed:
            pass
        finally:
            self._clients.discard(client)
            sender.cancel()

    def _on_message(self, client: _Client, message: bytes | str) -> None:
        try:
            if not client.can_drive:
                raise MessageRejected("unauthorized", "this connection is view only (no session token)")
            if isinstance(message, str):
                press = decode_client_text(message)
                self.sim.submit_action(press.action)
            else:
                hands = HandsMessage.decode(message)
                self.hands_received += 1
                self.sim.submit_hands(hands, "headset")
        except MessageRejected as e:
            self.rejected[e.reason] += 1
        except Exception:  # a bug must not close the connection or stop the server: count and log it
            self.rejected["internal"] += 1
            _log.exception("client message raised; counted as rejected (internal)")

    async def _sender(self, client: _Client) -> None:
        ws = client.ws
        try:
            while True:
                await client.wake.wait()
                client.wake.clear()
                assets = self.sim.assets
                if client.scene_gen != assets.scene_gen:
                    info = dataclasses.replace(assets.info, can_drive=client.can_drive)
                    await ws.send(encode_text(info))
                    for mesh in assets.meshes:
                        await ws.send(mesh)
                    client.scene_gen = assets.scene_gen
                while client.texts:
                    await ws.send(client.texts.popleft())
                poses, client.poses = client.poses, None
                if poses is not None and struct.unpack_from("<I", poses, 4)[0] == client.scene_gen:
                    await ws.send(poses)
        except (ConnectionClosed, asyncio.CancelledError):
            pass

    def _on_tick(self, out: TickOutput) -> None:
        """Called on the sim thread after every tick."""
        if self._loop is not None and not self._loop.is_closed():
            with contextlib.suppress(RuntimeError):  # the loop is shutting down
                self._loop.call_soon_threadsafe(self._broadcast, out)

    def _broadcast(self, out: TickOutput) -> None:
        if out.status is not None:
            self.last_status = out.status
        texts = [encode_text(c) for c in out.cues]
        if out.status is not None:
            texts.append(encode_text(out.status))
        for client in self._clients:
            client.poses = out.poses
            client.texts.extend(texts)
            client.wake.set()


def _json_response(status: int, obj: dict) -> Response:
    body = json.dumps(obj).encode()
    reason = {200: "OK", 403: "Forbidden", 404: "Not Found"}.get(status, "")
    return Response(
        status, reason, Headers([("Content-Type", "application/json"), ("Cache-Control", "no-cache")]), body
    )


def _text_response(status: int, text: str) -> Response:
    reason = {404: "Not Found"}.get(status, "")
    return Response(status, reason, Headers([("Content-Type", "text/plain; charset=utf-8")]), text.encode())
