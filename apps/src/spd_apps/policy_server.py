"""The policy server: a policy over a WebSocket in the openpi style (belongs in spd-policy, e.g. `serving`).

Protocol (binary frames, msgpack with numpy arrays as openpi's `msgpack_numpy` encodes them):

    server -> client, on connect:  metadata {"policy", "action_dim", "rate_hz", "image_every_steps",
                                   "execute_steps", "cameras", "image_hw", "units", ...}
    client -> server, every 30 Hz step:
        {"proprio": (56,) float [rad], "prev_action": (56,) float [rad], "timestamp_s": float,
         "images": (K, 168, 224, 3) uint8 (on image steps: every `image_every_steps`-th step), "reset": bool}
    server -> client:
        {"actions": (n, 56) float32 [rad] (n = execute_steps on image steps, else 0),
         "next_is_image_step": bool, "server_timing": {"infer_ms": float}}
    on an error: a text frame with the error, then close (code 1011), as openpi does

HTTP GET /healthz answers 200 "OK". Every connection gets its own `PolicyRuntime` session (its own KV cache)
over the one loaded model. Binds 127.0.0.1 by default; on another address a token is required (clients
send `Authorization: Bearer <token>`).
"""

from __future__ import annotations

import asyncio
import http
import logging
import secrets
import threading
import time
from collections.abc import Callable

import numpy as np

from spd_apps import msgpack_numpy

_log = logging.getLogger(__name__)


class PolicyServer:
    def __init__(
        self,
        make_session: Callable[[], object],
        host: str = "127.0.0.1",
        port: int = 8000,
        token: str | None = None,
    ):
        self.make_session = make_session
        self.host, self.port = host, port
        self.token = token
        self.ready = threading.Event()
        self._stop: asyncio.Future | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.connections = 0

    # --- HTTP side
    def _process_request(self, connection, request):
        if request.path == "/healthz":
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        if self.token is not None and request.headers.get("Authorization") != f"Bearer {self.token}":
            return connection.respond(http.HTTPStatus.UNAUTHORIZED, "missing or wrong token\n")
        return None

    # --- WebSocket side
    async def _handler(self, ws) -> None:
        import websockets

        session = await asyncio.to_thread(self.make_session)
        self.connections += 1
        packer = msgpack_numpy.Packer()
        await ws.send(packer.pack(session.metadata()))
        try:
            async for message in ws:
                if isinstance(message, str):
                    raise ValueError("expected binary msgpack frames, got text")
                obs = msgpack_numpy.unpackb(message)
                t0 = time.perf_counter()
                reply = await asyncio.to_thread(self._infer, session, obs)
                reply["server_timing"] = {"infer_ms": 1e3 * (time.perf_counter() - t0)}
                await ws.send(packer.pack(reply))
        except websockets.ConnectionClosed:
            return
        except Exception as e:
            _log.exception("policy server: request failed")
            await ws.send(f"spd serve: error: {type(e).__name__}: {e}")
            await ws.close(code=1011, reason="internal error")

    @staticmethod
    def _infer(session, obs: dict) -> dict:
        obs = {k.decode() if isinstance(k, bytes) else k: v for k, v in obs.items()}
        if obs.get("reset"):
            session.reset()
        missing = [k for k in ("proprio", "prev_action", "timestamp_s") if k not in obs]
        if missing:
            raise ValueError(
                f"observation lacks {missing}; keys: proprio, prev_action, timestamp_s, images, reset"
            )
        actions = session.step(
            obs["proprio"], obs["prev_action"], float(obs["timestamp_s"]), obs.get("images")
        )
        dim = session.metadata()["action_dim"]
        return {
            "actions": np.zeros((0, dim), np.float32) if actions is None else actions.astype(np.float32),
            "next_is_image_step": bool(session.is_image_step()),
        }

    async def serve_async(self, duration_s: float | None = None) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._stop = self._loop.create_future()
        async with serve(
            self._handler,
            self.host,
            self.port,
            process_request=self._process_request,
            compression=None,
            max_size=None,
        ) as server:
            self.port = server.sockets[0].getsockname()[1]
            self.ready.set()
            if duration_s is None:
                await self._stop
            else:
                await asyncio.wait([self._stop], timeout=duration_s)

    def serve_forever(self, duration_s: float | None = None) -> None:
        asyncio.run(self.serve_async(duration_s))

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(lambda: self._stop.done() or self._stop.set_result(None))


def needs_token(host: str) -> bool:
    return host not in ("127.0.0.1", "localhost", "::1")


def new_token() -> str:
    return secrets.token_urlsafe(16)


class RemotePolicy:
    """Client of a policy server with the `PolicyRuntime` interface (`reset`, `step`, `metadata`), for deploy."""

    def __init__(self, url: str, token: str | None = None, timeout_s: float = 30.0):
        from websockets.sync.client import connect

        headers = {"Authorization": f"Bearer {token}"} if token else None
        self.ws = connect(
            url, additional_headers=headers, max_size=None, compression=None, open_timeout=timeout_s
        )
        self._meta = msgpack_numpy.unpackb(self.ws.recv(timeout=timeout_s))
        self._meta = {k.decode() if isinstance(k, bytes) else k: v for k, v in self._meta.items()}
        self._reset_next = True
        self._next_image = True
        self.timeout_s = timeout_s

    def metadata(self) -> dict:
        return self._meta

    def reset(self) -> None:
        self._reset_next = True
        self._next_image = True

    def is_image_step(self) -> bool:
        return self._next_image

    def step(self, q_rad, prev_action_rad, t_s, images=None):
        obs = {
            "proprio": np.asarray(q_rad, np.float32),
            "prev_action": np.asarray(prev_action_rad, np.float32),
            "timestamp_s": float(t_s),
            "reset": self._reset_next,
        }
        if images is not None:
            obs["images"] = np.asarray(images, np.uint8)
        self._reset_next = False
        self.ws.send(msgpack_numpy.packb(obs))
        reply = self.ws.recv(timeout=self.timeout_s)
        if isinstance(reply, str):
            raise RuntimeError(reply)
        reply = msgpack_numpy.unpackb(reply)
        reply = {k.decode() if isinstance(k, bytes) else k: v for k, v in reply.items()}
        self._next_image = bool(reply["next_is_image_step"])
        a = np.asarray(reply["actions"], np.float64)
        return a if len(a) else None

    def close(self) -> None:
        self.ws.close()
