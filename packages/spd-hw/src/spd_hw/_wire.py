"""The wire format: one message = three ZeroMQ frames `[topic, header, payload]`.

    frame 0  topic, UTF-8 (ZeroMQ SUB sockets filter on this frame's prefix)
    frame 1  header, UTF-8 JSON object:
             {"v": 1, "topic": str, "seq": int >= 0, "t_ns": int (monotonic clock, ns),
              "fields": [{"name": str, "dtype": str, "shape": [int, ...], "offset": int}, ...]}
    frame 2  payload: the raw bytes of every field, C order, each starting at its `offset`
             (offsets are multiples of `ALIGN_BYTES` = 8; `dtype` is a little-endian numpy dtype string
             from `DTYPES`)

Decoding returns numpy arrays that are views into the received payload frame (no copy; read-only when the
frame is immutable). Anything that does not match this description is rejected with `MalformedMessage`,
whose `reason` is one of `REJECT_REASONS`; receivers count reasons in a `RejectCounter` and keep running.
`decode` raises nothing else for any input (property-tested with arbitrary frames and mutated headers:
`tests/test_wire_fuzz.py`): JSON nested past Python's recursion limit and integers longer than Python
parses are `bad_json`, a `dtype` that is not a string is `unknown_dtype`, and any other failure while
decoding is `bad_header`.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import math
import reprlib
from collections import Counter
from collections.abc import Mapping, Sequence

import numpy as np

from spd_hw._errors import MalformedMessage

WIRE_VERSION = 1
MAX_HEADER_BYTES = 64 * 1024
MAX_PAYLOAD_BYTES = 32 * 1024 * 1024
"""Frames larger than this are rejected before any parsing (a camera set of 3 JPEGs is ~30 KiB)."""
MAX_FIELDS = 64
MAX_NDIM = 8
ALIGN_BYTES = 8
"""Every field's payload offset is a multiple of this (`misaligned` otherwise)."""
_ALIGN = ALIGN_BYTES

DTYPES: frozenset[str] = frozenset(
    ["|b1", "|u1", "|i1", "<u2", "<i2", "<u4", "<i4", "<u8", "<i8", "<f4", "<f8"]
)
"""Dtypes allowed on the wire (numpy `dtype.str`)."""
_NP_DTYPES = {s: np.dtype(s) for s in DTYPES}

REJECT_REASONS: tuple[str, ...] = (
    "frame_count",
    "oversized",
    "bad_json",
    "bad_header",
    "missing_field",
    "unsupported_version",
    "topic_mismatch",
    "unknown_dtype",
    "bad_shape",
    "byte_length",
    "misaligned",
    "schema",
    "non_finite",
)

_log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Message:
    """A decoded message. `fields` maps names to arrays (views into the payload frame)."""

    topic: str
    seq: int
    t_ns: int
    fields: Mapping[str, np.ndarray]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.fields[name]
        except KeyError:
            raise MalformedMessage(
                "schema", f"topic {self.topic!r} has no field {name!r}; fields: {sorted(self.fields)}"
            ) from None


_LAYOUT_CACHE_MAX = 256
_encode_layouts: dict[tuple, tuple[str, tuple[int, ...], int]] = {}
_decode_layouts: dict[str, tuple[tuple[tuple[str, np.dtype, int, int, tuple[int, ...]], ...], int]] = {}
"""Layouts seen before (a topic's field names, dtypes and shapes rarely change): encode reuses the fields
JSON and offsets; decode reuses a validated field list, keyed by `repr()` of the parsed `fields` list: the
whole field description with its Python types (so `56`, `56.0` and `true` are different keys), never the
header text (JSON escapes and duplicate keys let two texts hide different field lists behind one suffix).
The header is still parsed and checked in full every time."""
_short = reprlib.Repr()
_short.maxlevel, _short.maxstring, _short.maxother = 3, 60, 60


def encode(topic: str, seq: int, t_ns: int, fields: Mapping[str, np.ndarray]) -> list[bytes]:
    """Encode arrays into the three frames (one copy of the data into the payload)."""
    arrays = []
    for name, value in fields.items():
        a = np.asarray(value)
        if a.dtype.byteorder == ">":
            a = a.astype(a.dtype.newbyteorder("<"))
        arrays.append((name, a))
    key = tuple((name, a.dtype.str, a.shape) for name, a in arrays)
    layout = _encode_layouts.get(key)
    if layout is None:
        specs, offsets, offset = [], [], 0
        for name, a in arrays:
            dt = a.dtype.str
            if dt not in DTYPES:
                raise MalformedMessage(
                    "unknown_dtype", f"field {name!r} has dtype {dt}; allowed: {sorted(DTYPES)}"
                )
            specs.append({"name": name, "dtype": dt, "shape": list(a.shape), "offset": offset})
            offsets.append(offset)
            offset += -(-a.nbytes // _ALIGN) * _ALIGN
        layout = (json.dumps(specs, separators=(",", ":")), tuple(offsets), offset)
        if len(_encode_layouts) >= _LAYOUT_CACHE_MAX:
            _encode_layouts.clear()
        _encode_layouts[key] = layout
    fields_json, offsets, total = layout
    payload = bytearray(total)
    for off, (_name, a) in zip(offsets, arrays):
        if a.nbytes:
            np.frombuffer(payload, dtype=a.dtype, count=a.size, offset=off)[:] = a.reshape(-1)
    header = (
        f'{{"v":{WIRE_VERSION},"topic":{json.dumps(topic)},"seq":{int(seq)},"t_ns":{int(t_ns)},'
        f'"fields":{fields_json}}}'
    )
    return [topic.encode(), header.encode(), bytes(payload)]


def _buffer(frame: object) -> memoryview:
    buf = getattr(frame, "buffer", None)  # zmq.Frame (received with copy=False)
    return memoryview(buf if buf is not None else frame)  # type: ignore[arg-type]


def decode(frames: Sequence[object]) -> Message:
    """Decode `[topic, header, payload]` frames (bytes, bytearray, memoryview or zmq.Frame) without copying."""
    if len(frames) != 3:
        raise MalformedMessage(
            "frame_count", f"expected 3 frames (topic, header, payload), got {len(frames)}"
        )
    topic_b, header_b, payload = (_buffer(f) for f in frames)
    if header_b.nbytes > MAX_HEADER_BYTES:
        raise MalformedMessage("oversized", f"header of {header_b.nbytes} B > {MAX_HEADER_BYTES} B")
    if payload.nbytes > MAX_PAYLOAD_BYTES:
        raise MalformedMessage("oversized", f"payload of {payload.nbytes} B > {MAX_PAYLOAD_BYTES} B")
    try:
        return _decode(topic_b, header_b, payload)
    except MalformedMessage:
        raise
    except Exception as e:
        raise MalformedMessage("bad_header", f"{type(e).__name__}: {_short.repr(str(e))}") from None


def _decode(topic_b: memoryview, header_b: memoryview, payload: memoryview) -> Message:
    try:
        header = json.loads(bytes(header_b).decode())
        topic = bytes(topic_b).decode()
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise MalformedMessage("bad_json", str(e)) from None
    except RecursionError:
        raise MalformedMessage(
            "bad_json", "header JSON nested deeper than the parser's recursion limit"
        ) from None
    except ValueError as e:  # integers with more digits than sys.get_int_max_str_digits()
        raise MalformedMessage("bad_json", _short.repr(str(e))) from None
    if not isinstance(header, dict):
        raise MalformedMessage("bad_header", f"header is a {type(header).__name__}, not an object")
    for key in ("v", "topic", "seq", "t_ns", "fields"):
        if key not in header:
            raise MalformedMessage("missing_field", f"header lacks {key!r}")
    if header["v"] != WIRE_VERSION:
        raise MalformedMessage(
            "unsupported_version", f"wire version {header['v']!r}, expected {WIRE_VERSION}"
        )
    if header["topic"] != topic:
        raise MalformedMessage("topic_mismatch", f"frame topic {topic!r} != header topic {header['topic']!r}")
    seq, t_ns, specs = header["seq"], header["t_ns"], header["fields"]
    if not (_is_int(seq) and seq >= 0 and _is_int(t_ns)):
        raise MalformedMessage("bad_header", f"seq {seq!r} / t_ns {t_ns!r} must be integers, seq >= 0")
    if not isinstance(specs, list) or len(specs) > MAX_FIELDS:
        raise MalformedMessage("bad_header", f"'fields' must be a list of at most {MAX_FIELDS} entries")
    try:
        key = repr(specs)
    except RecursionError:
        raise MalformedMessage("bad_header", "'fields' nested too deeply") from None
    cached = _decode_layouts.get(key)
    if cached is not None:
        layout, max_end = cached
        if max_end > payload.nbytes:
            raise MalformedMessage(
                "byte_length", f"fields need {max_end} payload bytes, got {payload.nbytes}"
            )
        fields = {
            name: np.frombuffer(payload, dtype=dtype, count=count, offset=offset).reshape(shape)
            for name, dtype, count, offset, shape in layout
        }
        return Message(topic=topic, seq=seq, t_ns=t_ns, fields=fields)
    fields: dict[str, np.ndarray] = {}
    spans = []
    layout = []
    for spec in specs:
        name, arr, start, end = _field(spec, payload)
        if name in fields:
            raise MalformedMessage("bad_header", f"field {name!r} appears twice")
        fields[name] = arr
        spans.append((start, end, name))
        layout.append((name, arr.dtype, arr.size, start, arr.shape))
    spans.sort()
    for (_s0, e0, n0), (s1, _e1, n1) in itertools.pairwise(spans):
        if s1 < e0:
            raise MalformedMessage("byte_length", f"fields {n0!r} and {n1!r} overlap in the payload")
    if len(_decode_layouts) >= _LAYOUT_CACHE_MAX:
        _decode_layouts.clear()
    _decode_layouts[key] = (tuple(layout), max((e for _s, e, _n in spans), default=0))
    return Message(topic=topic, seq=seq, t_ns=t_ns, fields=fields)


def _is_int(x: object) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _field(spec: object, payload: memoryview) -> tuple[str, np.ndarray, int, int]:
    if not isinstance(spec, dict):
        raise MalformedMessage("bad_header", f"field entry {_short.repr(spec)} is not an object")
    for key in ("name", "dtype", "shape", "offset"):
        if key not in spec:
            raise MalformedMessage("missing_field", f"field entry lacks {key!r}: {_short.repr(spec)}")
    name, dt, shape, offset = spec["name"], spec["dtype"], spec["shape"], spec["offset"]
    if not isinstance(name, str):
        raise MalformedMessage("bad_header", f"field name {_short.repr(name)} is not a string")
    if not isinstance(dt, str) or dt not in DTYPES:
        raise MalformedMessage(
            "unknown_dtype", f"field {name!r} dtype {_short.repr(dt)}; allowed: {sorted(DTYPES)}"
        )
    if (
        not isinstance(shape, list)
        or len(shape) > MAX_NDIM
        or not all(_is_int(s) and 0 <= s <= MAX_PAYLOAD_BYTES for s in shape)
    ):
        raise MalformedMessage(
            "bad_shape", f"field {name!r} shape {_short.repr(shape)} is not a list of sizes >= 0"
        )
    if not _is_int(offset) or offset < 0:
        raise MalformedMessage(
            "byte_length", f"field {name!r} offset {_short.repr(offset)} is not an integer >= 0"
        )
    if offset % _ALIGN:
        raise MalformedMessage("misaligned", f"field {name!r} offset {offset} is not a multiple of {_ALIGN}")
    dtype = _NP_DTYPES[dt]
    count = math.prod(shape)
    end = offset + count * dtype.itemsize
    if end > payload.nbytes:
        raise MalformedMessage(
            "byte_length",
            f"field {name!r} needs bytes [{offset}, {end}) but the payload has {payload.nbytes}",
        )
    arr = np.frombuffer(payload, dtype=dtype, count=count, offset=offset).reshape(shape)
    return name, arr, offset, end


class RejectCounter:
    """Counts rejected messages by reason and logs them (first of each reason, then every `log_every`-th)."""

    def __init__(self, where: str, log_every: int = 100):
        self.where = where
        self.log_every = log_every
        self.counts: Counter[str] = Counter()

    def reject(self, error: MalformedMessage) -> None:
        self.counts[error.reason] += 1
        n = self.counts[error.reason]
        if n == 1 or n % self.log_every == 0:
            _log.warning("%s: rejected message #%d for %s: %s", self.where, n, error.reason, error.detail)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


__all__ = [
    "ALIGN_BYTES",
    "DTYPES",
    "MAX_FIELDS",
    "MAX_HEADER_BYTES",
    "MAX_NDIM",
    "MAX_PAYLOAD_BYTES",
    "REJECT_REASONS",
    "WIRE_VERSION",
    "Message",
    "RejectCounter",
    "decode",
    "encode",
]
