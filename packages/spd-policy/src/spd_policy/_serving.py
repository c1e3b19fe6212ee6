"""A policy over a WebSocket in the openpi style: server, client and the msgpack-numpy codec.

Needs the `serve` extra (`pip install 'spd-policy[serve]'`: websockets, msgpack).

Protocol (binary frames, msgpack with numpy arrays as openpi's `openpi_client.msgpack_numpy` encodes them):

    server -> client, on connect:  metadata {"policy", "action_dim", "rate_hz", "image_every_steps",
                                   "execute_steps", "cameras", "image_hw", "units", ...}
    client -> server, every 30 Hz step:
        {"proprio": (56,) float [rad], "prev_action": (56,) float [rad], "timestamp_s": float,
         "images": (K, 168, 224, 3) uint8 (on image steps: every `image_every_steps`-th step), "reset": bool}
    server -> client:
        {"actions": (n, 56) float32 [rad] (n = execute_steps on image steps, else 0),
         "next_is_image_step": bool, "server_timing": {"infer_ms": float}}
    a rejected request: a text frame "policy server: rejected (<reason>): ..." and the connection keeps
    serving (reasons in `REJECT_REASONS`, counted in `PolicyServer.rejects`); an internal error: a text
    frame with the error, then close (code 1011), as openpi does

Hostile input: each client frame is at most `MAX_FRAME_BYTES` (websockets closes a larger one with 1009,
counted as `oversized`, before it is buffered); msgpack and the array codec allocate nothing a frame does not
carry (an array's declared shape must match its bytes); an observation is checked before it reaches the
session (keys, dtypes, shapes `(proprio_dim,)` / `(action_dim,)` / `(K, H, W, 3)` uint8, finite numbers,
`timestamp_s` increasing within a session, images exactly on image steps). Tested in
`tests/test_serving_hostile.py`.

HTTP GET /healthz answers 200 "OK". Every connection gets its own session (`make_session()`, e.g.
`PolicyRuntime.new_session`: its own KV cache) over the one loaded model. Binds 127.0.0.1 by default; on
another address a token is required (clients send `Authorization: Bearer <token>`).

Codec: an array travels as the map {b"__ndarray__": True, b"data": raw bytes, b"dtype": dtype.str,
b"shape": shape}; a numpy scalar as {b"__npgeneric__": True, b"data": item, b"dtype": dtype.str}. Object,
void and complex arrays are refused (openpi refuses them too).

    server = PolicyServer(PolicyRuntime.load("runs/pre").new_session, port=8000)
    server.serve_forever()                                   # or serve(runtime, host, port) below
    client = RemotePolicy("ws://127.0.0.1:8000")             # PolicyRuntime's interface: reset, step
"""

from __future__ import annotations

import asyncio
import http
import logging
import math
import secrets
import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from spd_policy._errors import InvalidInputError, MissingExtraError, PolicyServerError, SpdPolicyError

_log = logging.getLogger(__name__)

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
"""Bind addresses that need no token."""
MAX_FRAME_BYTES = 8 << 20
"""Largest client frame [bytes]: an image step (3 cameras of 168 x 224 x 3 uint8) is ~0.34 MB."""
REJECT_REASONS: tuple[str, ...] = (
    "oversized",
    "text_frame",
    "bad_msgpack",
    "not_a_map",
    "missing_key",
    "bad_array",
    "non_finite",
    "out_of_order",
    "image_step",
)
"""Why a request was rejected (`PolicyServer.rejects` counts them)."""


class RejectedRequest(SpdPolicyError, ValueError):
    """A client request the server refuses; `reason` is one of `REJECT_REASONS`."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        self.detail = detail
        super().__init__(f"rejected ({reason}): {detail}")


def _require(module: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as e:
        raise MissingExtraError(module.split(".")[0], "serve", "the policy server and client") from e


# ----------------------------------------------------------------------------------------------
# msgpack with numpy arrays, wire-compatible with openpi's msgpack_numpy


def pack_array(obj: Any) -> Any:
    if isinstance(obj, np.ndarray | np.generic) and obj.dtype.kind in ("V", "O", "c"):
        raise InvalidInputError(
            f"unsupported dtype for msgpack-numpy: {obj.dtype}; arrays of numbers or bools travel (kinds b, i, u, f)"
        )
    if isinstance(obj, np.ndarray):
        return {
            b"__ndarray__": True,
            b"data": np.ascontiguousarray(obj).tobytes(),
            b"dtype": obj.dtype.str,
            b"shape": obj.shape,
        }
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def _wire_dtype(spec: Any) -> np.dtype:
    dtype = np.dtype(spec) if isinstance(spec, str | bytes) else None
    if dtype is None or dtype.kind not in "biuf":
        raise InvalidInputError(
            f"array dtype {str(spec)[:40]} refused; arrays of numbers or bools travel (b, i, u, f)"
        )
    return dtype


def unpack_array(obj: dict) -> Any:
    """Arrays view the frame's bytes: the declared shape must match them exactly (nothing is allocated from
    a declaration), and object, void and complex dtypes are refused (an object array from bytes would be
    pointers)."""
    if b"__ndarray__" in obj:
        dtype = _wire_dtype(obj.get(b"dtype"))
        shape, data = obj.get(b"shape"), obj.get(b"data")
        if (
            not isinstance(data, bytes)
            or not isinstance(shape, list | tuple)
            or not all(isinstance(n, int) and n >= 0 for n in shape)
            or math.prod(shape) * dtype.itemsize != len(data)
        ):
            raise InvalidInputError(
                f"array of shape {str(shape)[:60]} does not match its {len(data or b'')} bytes"
            )
        return np.ndarray(buffer=data, dtype=dtype, shape=tuple(shape))
    if b"__npgeneric__" in obj:
        return _wire_dtype(obj.get(b"dtype")).type(obj[b"data"])
    return obj


def packb(obj: Any) -> bytes:
    return _require("msgpack").packb(obj, default=pack_array)


def unpackb(data: bytes) -> Any:
    """Decode one frame; arrays come back read-only (they view the frame's bytes)."""
    return _require("msgpack").unpackb(data, object_hook=unpack_array)


def _str_keys(d: dict) -> dict:
    return {k.decode() if isinstance(k, bytes) else k: v for k, v in d.items()}


# ----------------------------------------------------------------------------------------------
# Server


class PolicySession(Protocol):
    """What the server steps: `spd_policy._runtime.PolicyRuntime` (or a policy with its interface)."""

    def metadata(self) -> dict[str, Any]: ...

    def reset(self) -> None: ...

    def is_image_step(self) -> bool: ...

    def step(
        self, q_rad: np.ndarray, prev_action_rad: np.ndarray, t_s: float, images: np.ndarray | None = None
    ) -> np.ndarray | None: ...


class PolicyServer:
    """The WebSocket server; `serve_forever()` blocks (set `ready` once bound), `stop()` ends it."""

    def __init__(
        self,
        make_session: Callable[[], PolicySession],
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
        self.rejects: dict[str, int] = {}
        """Rejected requests by reason (all connections)."""

    def _reject(self, e: RejectedRequest) -> None:
        n = self.rejects[e.reason] = self.rejects.get(e.reason, 0) + 1
        if n == 1 or n % 100 == 0:
            _log.warning("policy server: rejected request #%d for %s: %s", n, e.reason, e.detail)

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
        meta = session.metadata()
        await ws.send(packb(meta))
        last_t_s: list[float | None] = [None]
        try:
            async for message in ws:
                try:
                    obs = _checked_observation(message, meta, session, last_t_s)
                except RejectedRequest as e:
                    self._reject(e)
                    await ws.send(f"policy server: {e}")
                    continue
                t0 = time.perf_counter()
                reply = await asyncio.to_thread(self._infer, session, obs)
                reply["server_timing"] = {"infer_ms": 1e3 * (time.perf_counter() - t0)}
                await ws.send(packb(reply))
        except websockets.ConnectionClosed:
            return
        except Exception as e:
            _log.exception("policy server: request failed")
            await ws.send(f"policy server: error: {type(e).__name__}: {e}")
            await ws.close(code=1011, reason="internal error")
        finally:
            sent = getattr(ws.protocol, "close_sent", None)
            if sent is not None and sent.code == 1009:  # the library refused a frame above MAX_FRAME_BYTES
                self._reject(RejectedRequest("oversized", f"frame above {MAX_FRAME_BYTES} bytes"))

    @staticmethod
    def _infer(session: PolicySession, obs: dict) -> dict:
        obs = _str_keys(obs)
        if obs.get("reset"):
            session.reset()
        missing = [k for k in ("proprio", "prev_action", "timestamp_s") if k not in obs]
        if missing:
            raise InvalidInputError(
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
        serve_ws = _require("websockets.asyncio.server").serve

        self._loop = asyncio.get_running_loop()
        self._stop = self._loop.create_future()
        async with serve_ws(
            self._handler,
            self.host,
            self.port,
            process_request=self._process_request,
            compression=None,
            max_size=MAX_FRAME_BYTES,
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


def _checked_observation(message: Any, meta: dict, session: PolicySession, last_t_s: list) -> dict:
    """The observation of one client frame, checked against the session's metadata, or `RejectedRequest`."""
    if isinstance(message, str):
        raise RejectedRequest("text_frame", "expected binary msgpack frames, got text")
    try:
        obs = unpackb(message)
    except Exception as e:
        raise RejectedRequest("bad_msgpack", f"{type(e).__name__}: {str(e)[:200]}") from None
    if not isinstance(obs, dict):
        raise RejectedRequest("not_a_map", f"the frame holds a {type(obs).__name__}, not a map")
    obs = _str_keys(obs)
    missing = [k for k in ("proprio", "prev_action", "timestamp_s") if k not in obs]
    if missing:
        raise RejectedRequest(
            "missing_key",
            f"observation lacks {missing}; keys: proprio, prev_action, timestamp_s, images, reset",
        )
    for key, dim in (
        ("proprio", meta.get("proprio_dim", meta["action_dim"])),
        ("prev_action", meta["action_dim"]),
    ):
        a = obs[key]
        if not isinstance(a, np.ndarray) or a.dtype.kind not in "fiu" or a.shape != (dim,):
            what = f"{a.dtype}{a.shape}" if isinstance(a, np.ndarray) else type(a).__name__
            raise RejectedRequest("bad_array", f"{key} is {what}; expected a ({dim},) float array [rad]")
        if not np.all(np.isfinite(a)):
            raise RejectedRequest("non_finite", f"{key} holds NaN or inf")
    t = obs["timestamp_s"]
    if isinstance(t, bool) or not isinstance(t, int | float | np.integer | np.floating) or not np.isfinite(t):
        raise RejectedRequest("bad_array", f"timestamp_s {str(t)[:40]} is not a finite number [s]")
    reset = obs.get("reset", False)
    if not isinstance(reset, bool | np.bool_):
        raise RejectedRequest("bad_array", f"reset is a {type(reset).__name__}, not a bool")
    if not reset and last_t_s[0] is not None and float(t) <= last_t_s[0]:
        raise RejectedRequest("out_of_order", f"timestamp_s {float(t)} after {last_t_s[0]} (must increase)")
    images = obs.get("images")
    if images is not None:
        shape = (len(meta["cameras"]), *meta["image_hw"], 3)
        if not isinstance(images, np.ndarray) or images.dtype != np.uint8 or images.shape != shape:
            what = (
                f"{images.dtype}{images.shape}" if isinstance(images, np.ndarray) else type(images).__name__
            )
            raise RejectedRequest("bad_array", f"images are {what}; expected uint8 {shape}")
    image_step = True if reset else session.is_image_step()
    if image_step != (images is not None):
        raise RejectedRequest(
            "image_step",
            "this is an image step: images are required"
            if image_step
            else "images sent on a step between images",
        )
    last_t_s[0] = float(t)
    return obs


def needs_token(host: str) -> bool:
    return host not in LOCAL_HOSTS


def new_token() -> str:
    return secrets.token_urlsafe(16)


def serve(
    runtime,
    host: str = "127.0.0.1",
    port: int = 8000,
    token: str | None = None,
    duration_s: float | None = None,
    announce: Callable[[str], None] = print,
) -> None:
    """Serve `runtime` (a `PolicyRuntime`; one `new_session()` per connection) until stopped or `duration_s`.

    Off localhost without a `token` a new one is made and announced; the address is announced once bound.
    """
    if token is None and needs_token(host):
        token = new_token()
        announce(f"bound off localhost: clients must send 'Authorization: Bearer {token}'")
    server = PolicyServer(runtime.new_session, host, port, token)

    def announce_address() -> None:
        server.ready.wait()
        announce(f"{runtime.checkpoint} at ws://{host}:{server.port} (GET /healthz; Ctrl-C stops)")

    threading.Thread(target=announce_address, daemon=True).start()
    server.serve_forever(duration_s)


# ----------------------------------------------------------------------------------------------
# Client


class RemotePolicy:
    """Client of a policy server with `PolicyRuntime`'s interface (`reset`, `step`, `metadata`)."""

    def __init__(self, url: str, token: str | None = None, timeout_s: float = 30.0):
        connect = _require("websockets.sync.client").connect

        headers = {"Authorization": f"Bearer {token}"} if token else None
        self.ws = connect(
            url, additional_headers=headers, max_size=None, compression=None, open_timeout=timeout_s
        )
        self._meta = _str_keys(unpackb(self.ws.recv(timeout=timeout_s)))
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

    def step(self, q_rad, prev_action_rad, t_s, images=None) -> np.ndarray | None:
        """As `PolicyRuntime.step`: (execute_steps, D) [rad] on image steps, else None."""
        obs = {
            "proprio": np.asarray(q_rad, np.float32),
            "prev_action": np.asarray(prev_action_rad, np.float32),
            "timestamp_s": float(t_s),
            "reset": self._reset_next,
        }
        if images is not None:
            obs["images"] = np.asarray(images, np.uint8)
        self._reset_next = False
        self.ws.send(packb(obs))
        reply = self.ws.recv(timeout=self.timeout_s)
        if isinstance(reply, str):
            raise PolicyServerError(reply)
        reply = _str_keys(unpackb(reply))
        self._next_image = bool(reply["next_is_image_step"])
        a = np.asarray(reply["actions"], np.float64)
        return a if len(a) else None

    def close(self) -> None:
        self.ws.close()
