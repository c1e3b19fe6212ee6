"""Every wire message between the spd-vr server and the WebXR client, defined once.

Binary messages (little-endian, one WebSocket binary message each; byte 0 is the `MsgType`):

    TEXTURE  server -> client, once per texture the meshes draw, before the MESH messages (connect, reset)
        header  `TEXTURE_HEADER` (20 B): type u8, kind u8 (`TextureKind`), reserved u16, scene_gen u32,
                texture_id u32 (MuJoCo's), width u32, height u32
        body    uint8 (height, width, 4) RGBA, row 0 at texture coordinate v = 0 (MuJoCo's upload order);
                a cube texture arrives as its six faces stacked (+x, -x, +y, -y, +z, -z), each width square,
                and the MESH UVs address that atlas (see `spd_sim.body_meshes`)

    MESH   server -> client, once per drawn body on connect and after every scene reset
        header  `MESH_HEADER` (24 B): type u8, index_bytes u8 (2 or 4), flags u16 (`MeshFlags`),
                scene_gen u32, body_id u32, n_vertices u32, n_faces u32, n_parts u32
        body    vertices  float32 (V, 3)  [m] in the BODY frame (MuJoCo, z up)
                uv        float32 (V, 2)  texture coordinates, only with `MeshFlags.UV`
                parts     (P,) of `MESH_PART` (12 B): n_faces u32, texture_id i32 (-1: none), rgba u8 x 4;
                          the parts cover the faces in order; texture colour is multiplied by the part's
                          RGBA, as MuJoCo draws it (robot alpha already applied)
                faces     uint16 or uint32 (F, 3) vertex indices (uint16 whenever V <= 65535)

    POSES  server -> client, every 60 Hz tick
        header  `POSES_HEADER` (24 B): type u8, flags u8 (`PoseFlags`), n_bodies u16, scene_gen u32,
                tick u32, hand_seq u32 (the last `HANDS.seq` applied before this tick stepped),
                sim_time_s f64
        body    float32 (n_bodies, 7): px, py, pz [m], qw, qx, qy, qz -- MuJoCo world frame (z up) and
                MuJoCo quaternion order w-x-y-z, bodies in `SceneInfo.bodies` order

    HANDS  client -> server, every XR frame (`HANDS_BYTES` = 1444 B exactly)
        header  `HANDS_HEADER` (16 B): type u8, flags u8 (`HandFlags`), reserved u16, seq u32,
                client_time_ms f64
        body    float32 (7,) head pose, then float32 (2, 25, 7) joint poses (left hand, then right hand; the
                25 `XRHand` joints in `HAND_JOINTS` order): px, py, pz [m], qx, qy, qz, qw -- the WebXR
                `local-floor` reference space (y up) and WebXR quaternion order x-y-z-w

Text messages are JSON objects with a `type` field: `SceneInfo` ("scene"), `Status` ("status") and `Cue`
("cue") from the server; `PedalPress` ("pedal") from the client.

The JavaScript end reads these numbers from `client/src/protocol.generated.js`, written by
`write_js_constants()` (`python -m spd_vr._messages`); `tests/test_messages.py` fails when the two disagree.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from spd_retarget import XRHAND_JOINTS
from spd_vr._errors import MessageRejected

PROTOCOL_VERSION = 2


class MsgType(enum.IntEnum):
    """Byte 0 of every binary message."""

    MESH = 1
    POSES = 2
    TEXTURE = 3
    HANDS = 16


class PoseFlags(enum.IntFlag):
    """`POSES.flags`: the collection state at the tick."""

    PAUSED = 1
    RECORDING = 2
    LEFT_CONTACT = 4
    RIGHT_CONTACT = 8


class MeshFlags(enum.IntFlag):
    """`MESH.flags`."""

    UV = 1


class TextureKind(enum.IntEnum):
    """`TEXTURE.kind`: what the MuJoCo texture was (both arrive as one 2-D image, see module docstring)."""

    TWO_D = 0
    CUBE = 1


class HandFlags(enum.IntFlag):
    """`HANDS.flags`: which parts of the frame hold tracked data (untracked parts are ignored)."""

    HEAD = 1
    LEFT = 2
    RIGHT = 4


MESH_HEADER = struct.Struct("<BBHIIIII")
MESH_PART = struct.Struct("<IiBBBB")
TEXTURE_HEADER = struct.Struct("<BBHIIII")
POSES_HEADER = struct.Struct("<BBHIIId")
HANDS_HEADER = struct.Struct("<BBHId")
MESH_FIELDS = ("type", "index_bytes", "flags", "scene_gen", "body_id", "n_vertices", "n_faces", "n_parts")
MESH_PART_FIELDS = ("n_faces", "texture_id", "r", "g", "b", "a")
TEXTURE_FIELDS = ("type", "kind", "reserved", "scene_gen", "texture_id", "width", "height")
POSES_FIELDS = ("type", "flags", "n_bodies", "scene_gen", "tick", "hand_seq", "sim_time_s")
HANDS_FIELDS = ("type", "flags", "reserved", "seq", "client_time_ms")

POSE_FLOATS = 7
"""Per body in POSES: position (3) + w-x-y-z quaternion (4)."""
JOINT_FLOATS = 7
"""Per joint (and the head) in HANDS: position (3) + x-y-z-w quaternion (4)."""
HAND_JOINTS: tuple[str, ...] = XRHAND_JOINTS
NUM_HAND_JOINTS = len(HAND_JOINTS)  # 25
HAND_SIDES: tuple[str, str] = ("left", "right")
HANDS_FLOATS = JOINT_FLOATS + 2 * NUM_HAND_JOINTS * JOINT_FLOATS  # 357
HANDS_BYTES = HANDS_HEADER.size + 4 * HANDS_FLOATS  # 1444
MAX_TEXT_BYTES = 4096
"""Longest text message a client may send; longer ones are rejected unparsed."""
MAX_POSITION_M = 20.0
"""|coordinate| bound for head and joint positions in HANDS (a room, generously)."""
QUAT_NORM_TOLERANCE = 0.05
"""Tracked quaternions must have |q| within this of 1."""

PEDAL_BUTTONS: tuple[str, ...] = ("checkpoint", "pause", "revert")
"""The three foot-pedal buttons, left to right (see `spd_vr._pedal` for what each does when)."""
CONTROL_ACTIONS: tuple[str, ...] = (*PEDAL_BUTTONS, "skip", "done")
"""What a `PedalPress` may name: a pedal button, or a direct action (skip: discard + reset; done: finish)."""
CUE_KINDS: tuple[str, ...] = (
    "checkpoint",
    "checkpoint_refused",
    "paused",
    "resumed",
    "revert",
    "skip",
    "done",
    "new_task",
    "view_only",
)

REJECT_REASONS: tuple[str, ...] = (
    "size",
    "type",
    "nonfinite",
    "range",
    "quaternion",
    "json",
    "unknown_message",
    "bad_action",
    "unauthorized",
    "too_long",
    "internal",
)
"""Why a client message was rejected; the server counts each (`SimServer.rejected`). `internal`: handling
the message raised something other than `MessageRejected` (a bug; the connection keeps serving)."""


# --------------------------------------------------------------------------------------------- binary


@dataclasses.dataclass(frozen=True)
class MeshPart:
    """A run of `n_faces` consecutive MESH faces drawn in one colour (and texture)."""

    n_faces: int
    texture_id: int
    """A TEXTURE message's `texture_id`, or -1: plain colour."""
    rgba: tuple[int, int, int, int]
    """0-255; multiplies the texture."""


@dataclasses.dataclass(frozen=True)
class MeshMessage:
    """One body's mesh (see module docstring for the byte layout)."""

    scene_gen: int
    body_id: int
    vertices_m: np.ndarray
    """(V, 3) float32, body frame."""
    faces: np.ndarray
    """(F, 3) integer vertex indices."""
    parts: tuple[MeshPart, ...]
    """Cover the faces in order."""
    uv: np.ndarray | None = None
    """(V, 2) float32 texture coordinates, or None."""

    def encode(self) -> bytes:
        v = np.ascontiguousarray(self.vertices_m, dtype="<f4").reshape(-1, 3)
        idx_bytes = 2 if len(v) <= 0xFFFF else 4
        f = np.ascontiguousarray(self.faces, dtype="<u2" if idx_bytes == 2 else "<u4").reshape(-1, 3)
        if sum(p.n_faces for p in self.parts) != len(f):
            raise ValueError(f"MESH parts cover {sum(p.n_faces for p in self.parts)} faces of {len(f)}")
        flags = MeshFlags.UV if self.uv is not None else 0
        head = MESH_HEADER.pack(
            MsgType.MESH, idx_bytes, flags, self.scene_gen, self.body_id, len(v), len(f), len(self.parts)
        )
        chunks = [head, v.tobytes()]
        if self.uv is not None:
            chunks.append(np.ascontiguousarray(self.uv, dtype="<f4").reshape(len(v), 2).tobytes())
        chunks += [MESH_PART.pack(p.n_faces, p.texture_id, *p.rgba) for p in self.parts]
        chunks.append(f.tobytes())
        return b"".join(chunks)

    @staticmethod
    def decode(buf: bytes) -> MeshMessage:
        t, idx_bytes, flags, gen, body, nv, nf, n_parts = MESH_HEADER.unpack_from(buf)
        if t != MsgType.MESH or idx_bytes not in (2, 4):
            raise MessageRejected("type", f"not a MESH message (type {t}, index bytes {idx_bytes})")
        has_uv = bool(flags & MeshFlags.UV)
        expect = MESH_HEADER.size + nv * (12 + 8 * has_uv) + n_parts * MESH_PART.size + nf * 3 * idx_bytes
        if len(buf) != expect:
            raise MessageRejected("size", f"MESH is {len(buf)} bytes, its header says {expect}")
        o = MESH_HEADER.size
        v = np.frombuffer(buf, "<f4", nv * 3, o).reshape(nv, 3)
        o += nv * 12
        uv = None
        if has_uv:
            uv = np.frombuffer(buf, "<f4", nv * 2, o).reshape(nv, 2)
            o += nv * 8
        parts = []
        for _ in range(n_parts):
            n, tex, *rgba = MESH_PART.unpack_from(buf, o)
            parts.append(MeshPart(n, tex, tuple(rgba)))
            o += MESH_PART.size
        f = np.frombuffer(buf, "<u2" if idx_bytes == 2 else "<u4", nf * 3, o).reshape(nf, 3)
        return MeshMessage(gen, body, v, f, tuple(parts), uv)

    @property
    def colors_rgba(self) -> np.ndarray:
        """(V, 4) uint8 per-vertex colour from the parts."""
        out = np.zeros((len(self.vertices_m), 4), np.uint8)
        f0 = 0
        for p in self.parts:
            out[self.faces[f0 : f0 + p.n_faces].reshape(-1)] = p.rgba
            f0 += p.n_faces
        return out


@dataclasses.dataclass(frozen=True)
class TextureMessage:
    """One texture image (see module docstring for the byte layout)."""

    scene_gen: int
    texture_id: int
    kind: int
    """`TextureKind`."""
    rgba: np.ndarray
    """(height, width, 4) uint8, row 0 at v = 0."""

    def encode(self) -> bytes:
        img = np.ascontiguousarray(self.rgba, dtype=np.uint8)
        h, w = img.shape[:2]
        head = TEXTURE_HEADER.pack(MsgType.TEXTURE, int(self.kind), 0, self.scene_gen, self.texture_id, w, h)
        return head + img.reshape(h, w, 4).tobytes()

    @staticmethod
    def decode(buf: bytes) -> TextureMessage:
        t, kind, _, gen, tex, w, h = TEXTURE_HEADER.unpack_from(buf)
        if t != MsgType.TEXTURE:
            raise MessageRejected("type", f"not a TEXTURE message (type {t})")
        if len(buf) != TEXTURE_HEADER.size + 4 * w * h:
            raise MessageRejected("size", f"TEXTURE is {len(buf)} bytes for {w} x {h}")
        img = np.frombuffer(buf, np.uint8, 4 * w * h, TEXTURE_HEADER.size).reshape(h, w, 4)
        return TextureMessage(gen, tex, kind, img)


@dataclasses.dataclass(frozen=True)
class PosesMessage:
    """Body poses of one tick (see module docstring for the byte layout)."""

    scene_gen: int
    tick: int
    hand_seq: int
    sim_time_s: float
    flags: int
    poses: np.ndarray
    """(n_bodies, 7) float32: px, py, pz, qw, qx, qy, qz (MuJoCo world, w-x-y-z)."""

    @staticmethod
    def encode_arrays(
        scene_gen: int,
        tick: int,
        hand_seq: int,
        sim_time_s: float,
        flags: int,
        xpos: np.ndarray,
        xquat_wxyz: np.ndarray,
    ) -> bytes:
        """Pack (n, 3) positions and (n, 4) w-x-y-z quaternions without building a dataclass (hot path)."""
        n = len(xpos)
        body = np.empty((n, POSE_FLOATS), dtype="<f4")
        body[:, :3] = xpos
        body[:, 3:] = xquat_wxyz
        head = POSES_HEADER.pack(
            MsgType.POSES, int(flags), n, scene_gen, tick & 0xFFFFFFFF, hand_seq & 0xFFFFFFFF, sim_time_s
        )
        return head + body.tobytes()

    def encode(self) -> bytes:
        p = np.asarray(self.poses)
        return PosesMessage.encode_arrays(
            self.scene_gen, self.tick, self.hand_seq, self.sim_time_s, self.flags, p[:, :3], p[:, 3:]
        )

    @staticmethod
    def decode(buf: bytes) -> PosesMessage:
        if len(buf) < POSES_HEADER.size:
            raise MessageRejected("size", f"POSES is {len(buf)} bytes, shorter than its header")
        t, flags, n, gen, tick, seq, sim_t = POSES_HEADER.unpack_from(buf)
        if t != MsgType.POSES:
            raise MessageRejected("type", f"not a POSES message (type {t})")
        if len(buf) != POSES_HEADER.size + 4 * POSE_FLOATS * n:
            raise MessageRejected("size", f"POSES is {len(buf)} bytes for {n} bodies")
        poses = np.frombuffer(buf, "<f4", n * POSE_FLOATS, POSES_HEADER.size).reshape(n, POSE_FLOATS)
        return PosesMessage(gen, tick, seq, sim_t, flags, poses)


@dataclasses.dataclass(frozen=True)
class HandsMessage:
    """One XR frame of tracking (see module docstring for the byte layout). WebXR frame: y up, x-y-z-w."""

    seq: int
    client_time_ms: float
    head: np.ndarray | None
    """(7,) px, py, pz, qx, qy, qz, qw, or None when not tracked."""
    joints: dict[str, np.ndarray | None]
    """side -> (25, 7) px, py, pz, qx, qy, qz, qw per `HAND_JOINTS` joint, or None when not tracked."""

    def wrist(self, side: str) -> tuple[np.ndarray, np.ndarray] | None:
        """(position (3,) [m], quaternion (4,) x-y-z-w) of the wrist joint in the WebXR frame, or None."""
        j = self.joints.get(side)
        if j is None:
            return None
        return j[0, :3].astype(np.float64), j[0, 3:].astype(np.float64)

    def keypoints_m(self, side: str) -> np.ndarray | None:
        """(25, 3) joint positions [m] in the WebXR frame (spd-retarget's "webxr" convention), or None."""
        j = self.joints.get(side)
        return None if j is None else j[:, :3].astype(np.float64)

    def encode(self) -> bytes:
        flags = 0
        body = np.zeros(HANDS_FLOATS, dtype="<f4")
        if self.head is not None:
            flags |= HandFlags.HEAD
            body[:JOINT_FLOATS] = np.asarray(self.head).reshape(JOINT_FLOATS)
        for i, (side, flag) in enumerate(zip(HAND_SIDES, (HandFlags.LEFT, HandFlags.RIGHT), strict=True)):
            j = self.joints.get(side)
            if j is None:
                continue
            flags |= flag
            start = JOINT_FLOATS + i * NUM_HAND_JOINTS * JOINT_FLOATS
            body[start : start + NUM_HAND_JOINTS * JOINT_FLOATS] = np.asarray(j).reshape(-1)
        head = HANDS_HEADER.pack(MsgType.HANDS, int(flags), 0, self.seq & 0xFFFFFFFF, self.client_time_ms)
        return head + body.tobytes()

    @staticmethod
    def decode(buf: bytes) -> HandsMessage:
        """Parse and validate; raises `MessageRejected` with one of `REJECT_REASONS`."""
        if len(buf) != HANDS_BYTES:
            raise MessageRejected("size", f"HANDS must be {HANDS_BYTES} bytes, got {len(buf)}")
        t, flags, _, seq, client_ms = HANDS_HEADER.unpack_from(buf)
        if t != MsgType.HANDS:
            raise MessageRejected(
                "type", f"binary message type {t}; clients may only send HANDS ({MsgType.HANDS})"
            )
        if flags & ~int(HandFlags.HEAD | HandFlags.LEFT | HandFlags.RIGHT):
            raise MessageRejected("type", f"unknown HANDS flags {flags:#x}")
        body = np.frombuffer(buf, "<f4", HANDS_FLOATS, HANDS_HEADER.size)
        head = body[:JOINT_FLOATS].copy() if flags & HandFlags.HEAD else None
        joints: dict[str, np.ndarray | None] = {}
        for i, (side, flag) in enumerate(zip(HAND_SIDES, (HandFlags.LEFT, HandFlags.RIGHT), strict=True)):
            start = JOINT_FLOATS + i * NUM_HAND_JOINTS * JOINT_FLOATS
            block = body[start : start + NUM_HAND_JOINTS * JOINT_FLOATS].reshape(
                NUM_HAND_JOINTS, JOINT_FLOATS
            )
            joints[side] = block.copy() if flags & flag else None
        tracked = [a.reshape(-1, JOINT_FLOATS) for a in (head, *joints.values()) if a is not None]
        if not np.isfinite(client_ms):
            raise MessageRejected("nonfinite", "client_time_ms is not finite")
        if tracked:
            poses = np.concatenate(tracked)
            if not np.all(np.isfinite(poses)):
                raise MessageRejected("nonfinite", "a tracked pose holds NaN or inf")
            if np.any(np.abs(poses[:, :3]) > MAX_POSITION_M):
                raise MessageRejected("range", f"a position is farther than {MAX_POSITION_M} m")
            norms = np.linalg.norm(poses[:, 3:], axis=1)
            if np.any(np.abs(norms - 1.0) > QUAT_NORM_TOLERANCE):
                raise MessageRejected("quaternion", "a tracked quaternion is not unit length")
        return HandsMessage(seq, float(client_ms), head, joints)


# ----------------------------------------------------------------------------------------------- text


@dataclasses.dataclass(frozen=True)
class BodyInfo:
    id: int
    name: str


@dataclasses.dataclass(frozen=True)
class SceneInfo:
    """Sent on connect and after every reset, before that scene's TEXTURE and MESH messages."""

    scene_gen: int
    scene: str
    task: str
    prompt: str
    target_duration_s: float
    bodies: list[BodyInfo]
    """Bodies with a mesh, in POSES order."""
    world_position_xr_m: tuple[float, float, float]
    """Where the MuJoCo world origin sits in the WebXR `local-floor` space (y up) [m]."""
    world_quat_xr_xyzw: tuple[float, float, float, float]
    """Rotation WebXR <- MuJoCo world, x-y-z-w (see `spd_vr._frames`)."""
    can_drive: bool
    """False for a view-only connection (LAN mode without the session token)."""
    textures: int = 0
    """TEXTURE messages that follow this one (before the MESH messages)."""
    protocol: int = PROTOCOL_VERSION
    type: str = "scene"


@dataclasses.dataclass(frozen=True)
class Status:
    """Collection state, sent on every change and once a second."""

    paused: bool
    episode: int
    """Episodes started this session (1-based)."""
    ticks: int
    """Rows recorded in the current episode."""
    elapsed_s: float
    checkpoints: int
    contact: tuple[bool, bool]
    """(left, right) hand touching an object."""
    saved: int
    """Episodes finished (complete) this session."""
    type: str = "status"


@dataclasses.dataclass(frozen=True)
class Cue:
    """A short event the headset shows (and may sound); `kind` in `CUE_KINDS`."""

    kind: str
    text: str
    type: str = "cue"


@dataclasses.dataclass(frozen=True)
class PedalPress:
    """Client -> server: press a pedal button or run a direct action (`CONTROL_ACTIONS`)."""

    action: str
    type: str = "pedal"


def encode_text(message: SceneInfo | Status | Cue | PedalPress) -> str:
    return json.dumps(dataclasses.asdict(message), separators=(",", ":"))


def decode_client_text(text: str) -> PedalPress:
    """Parse a client text message; raises `MessageRejected`."""
    if len(text) > MAX_TEXT_BYTES:
        raise MessageRejected("too_long", f"text message of {len(text)} characters (max {MAX_TEXT_BYTES})")
    try:
        obj: Any = json.loads(text)
    except ValueError as e:  # also integers longer than Python parses
        raise MessageRejected("json", f"not JSON: {str(e)[:200]}") from None
    except RecursionError:
        raise MessageRejected("json", "JSON nested deeper than the parser's recursion limit") from None
    if not isinstance(obj, dict) or obj.get("type") != "pedal":
        kind = obj.get("type") if isinstance(obj, dict) else type(obj).__name__
        raise MessageRejected("unknown_message", f"unknown client message {kind!r}; valid: 'pedal'")
    action = obj.get("action")
    if action not in CONTROL_ACTIONS:
        raise MessageRejected("bad_action", f"unknown action {action!r}; valid: {', '.join(CONTROL_ACTIONS)}")
    return PedalPress(action)


# ------------------------------------------------------------------------------------ JS constants

JS_CONSTANTS_PATH = Path(__file__).resolve().parents[2] / "client" / "src" / "protocol.generated.js"


def _offsets(s: struct.Struct, fields: tuple[str, ...]) -> dict[str, int]:
    out, off = {}, 0
    for name, code in zip(fields, s.format.lstrip("<"), strict=True):
        out[name] = off
        off += struct.calcsize("<" + code)
    assert off == s.size
    return out


def js_constants() -> str:
    """The JavaScript module `client/src/protocol.generated.js` (the client's copy of these layouts)."""

    def js(value: Any) -> str:
        return json.dumps(value)

    layouts = {
        "MESH": {"bytes": MESH_HEADER.size, **_offsets(MESH_HEADER, MESH_FIELDS)},
        "MESH_PART": {"bytes": MESH_PART.size, **_offsets(MESH_PART, MESH_PART_FIELDS)},
        "TEXTURE": {"bytes": TEXTURE_HEADER.size, **_offsets(TEXTURE_HEADER, TEXTURE_FIELDS)},
        "POSES": {"bytes": POSES_HEADER.size, **_offsets(POSES_HEADER, POSES_FIELDS)},
        "HANDS": {"bytes": HANDS_HEADER.size, **_offsets(HANDS_HEADER, HANDS_FIELDS)},
    }
    lines = [
        "// GENERATED by `python -m spd_vr._messages` from spd_vr/messages.py: do not edit.",
        "// Byte layouts are little-endian; see messages.py for the meaning of each field.",
        f"export const PROTOCOL_VERSION = {PROTOCOL_VERSION};",
        f"export const MSG = {js({m.name: int(m) for m in MsgType})};",
        f"export const POSE_FLAGS = {js({f.name: int(f) for f in PoseFlags})};",
        f"export const HAND_FLAGS = {js({f.name: int(f) for f in HandFlags})};",
        f"export const MESH_FLAGS = {js({f.name: int(f) for f in MeshFlags})};",
        f"export const TEXTURE_KIND = {js({k.name: int(k) for k in TextureKind})};",
        f"export const HEADER = {js(layouts)};",
        f"export const POSE_FLOATS = {POSE_FLOATS};",
        f"export const JOINT_FLOATS = {JOINT_FLOATS};",
        f"export const HAND_JOINTS = {js(list(HAND_JOINTS))};",
        f"export const HAND_SIDES = {js(list(HAND_SIDES))};",
        f"export const HANDS_FLOATS = {HANDS_FLOATS};",
        f"export const HANDS_BYTES = {HANDS_BYTES};",
        f"export const PEDAL_BUTTONS = {js(list(PEDAL_BUTTONS))};",
        f"export const CONTROL_ACTIONS = {js(list(CONTROL_ACTIONS))};",
        f"export const CUE_KINDS = {js(list(CUE_KINDS))};",
        "",
    ]
    return "\n".join(lines)


def write_js_constants(path: Path = JS_CONSTANTS_PATH) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(js_constants())
    return path


if __name__ == "__main__":
    print(write_js_constants())
