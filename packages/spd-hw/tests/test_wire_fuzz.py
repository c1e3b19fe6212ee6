"""Property tests of the wire decoder: any bytes either decode or raise `MalformedMessage`, nothing else.

Two generators: arbitrary frames (random bytes, random JSON of any shape and depth), and valid messages whose
header JSON is mutated one value at a time (every key of the header and of each field entry replaced by an
arbitrary JSON value, deep nesting, over-long integers, lists and objects where strings belong)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spd_hw import _wire as wire
from spd_hw._errors import MalformedMessage

_SETTINGS = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])

_json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=False),
    st.text(max_size=12),
    st.sampled_from(sorted(wire.DTYPES)),
)
_json = st.recursive(
    _json_leaf,
    lambda kids: st.one_of(
        st.lists(kids, max_size=4), st.dictionaries(st.text(max_size=6), kids, max_size=4)
    ),
    max_leaves=12,
)


def _deep(depth: int, kind: str) -> str:
    return ("[" * depth + "]" * depth) if kind == "list" else ('{"a":' * depth + "1" + "}" * depth)


_hostile_text = st.one_of(
    st.builds(_deep, st.integers(10, 30_000), st.just("list")),
    st.builds(_deep, st.integers(10, 10_000), st.just("dict")),
    st.integers(4_301, 20_000).map(lambda n: "1" * n),  # Python refuses ints of more than 4300 digits
    st.just("NaN"),
    st.just("-Infinity"),
    st.just('"\\ud800"'),
)


def _decode_or_reject(frames) -> None:
    try:
        wire.decode(frames)
    except MalformedMessage as e:
        assert e.reason in wire.REJECT_REASONS, e.reason


def _valid():
    return wire.encode(
        "command",
        3,
        99,
        {"q_rad": np.arange(56.0), "jpeg": np.arange(13, dtype=np.uint8), "t": np.int64(5), "b": np.bool_(1)},
    )


@_SETTINGS
@given(st.lists(st.binary(max_size=300), min_size=0, max_size=5))
def test_arbitrary_frames_decode_or_are_rejected(frames):
    _decode_or_reject(frames)


@_SETTINGS
@given(_json, st.binary(max_size=600))
def test_arbitrary_json_headers_decode_or_are_rejected(header, payload):
    _decode_or_reject([b"command", json.dumps(header).encode(), payload])


@_SETTINGS
@given(_hostile_text, st.booleans())
def test_hostile_json_text_anywhere_in_the_header_is_rejected(text, in_field):
    topic, header, payload = _valid()
    h = json.loads(header)
    placeholder = "__HOSTILE__"
    if in_field:
        h["fields"][0]["dtype"] = placeholder
    else:
        h["seq"] = placeholder
    raw = json.dumps(h).replace(f'"{placeholder}"', text).encode()
    if len(raw) <= wire.MAX_HEADER_BYTES:
        _decode_or_reject([topic, raw, payload])


_HEADER_KEYS = ("v", "topic", "seq", "t_ns", "fields")
_FIELD_KEYS = ("name", "dtype", "shape", "offset")


@_SETTINGS
@given(
    st.data(),
    st.sampled_from(["header", "field", "drop", "payload"]),
)
def test_mutated_valid_headers_decode_or_are_rejected(data, where):
    topic, header, payload = _valid()
    h = json.loads(header)
    if where == "header":
        h[data.draw(st.sampled_from(_HEADER_KEYS))] = data.draw(_json)
    elif where == "field":
        i = data.draw(st.integers(0, len(h["fields"]) - 1))
        h["fields"][i][data.draw(st.sampled_from(_FIELD_KEYS))] = data.draw(_json)
    elif where == "drop":
        i = data.draw(st.integers(0, len(h["fields"]) - 1))
        h["fields"][i].pop(data.draw(st.sampled_from(_FIELD_KEYS)))
    else:
        payload = payload[: data.draw(st.integers(0, len(payload)))]
    _decode_or_reject([topic, json.dumps(h).encode(), payload])
    _decode_or_reject([topic, json.dumps(h).encode(), payload])  # the second time through the layout cache


def _decoded_fields(frames):
    msg = wire.decode(frames)
    return {k: (v.dtype.str, v.shape) for k, v in msg.fields.items()}


@_SETTINGS
@given(st.sampled_from(_FIELD_KEYS), _json)
def test_the_layout_cache_never_serves_a_header_whose_fields_differ(key, value):
    """A header that spells `fields` differently (a JSON escape) and hides a cached field list in another key
    must be decoded from its own fields, not from the cache."""
    t, h, p = wire.encode("cache_probe", 0, 1, {"a": np.arange(4.0), "b": np.arange(3, dtype=np.uint8)})
    wire.decode([t, h, p])  # caches this layout
    hd = json.loads(h)
    own = [dict(f) for f in hd["fields"]]
    own[0][key] = value
    cached_text = json.dumps(hd["fields"], separators=(",", ":"))
    base = json.dumps({k: v for k, v in hd.items() if k != "fields"}, separators=(",", ":"))[:-1]
    spoof = f'{base},"fi\\u0065lds":{json.dumps(own)},"x\\"fields":{cached_text}}}'.encode()
    assert json.loads(spoof)["fields"] == own
    try:
        got = _decoded_fields([t, spoof, p])
    except MalformedMessage:
        return
    want = _decoded_fields([t, json.dumps({**hd, "fields": own}).encode(), p])
    assert got == want


@pytest.mark.parametrize("offset", [1, 4, 12])
def test_offsets_off_the_documented_alignment_are_rejected(offset):
    t, h, p = wire.encode("align", 0, 1, {"a": np.arange(2, dtype=np.uint8)})
    hd = json.loads(h)
    hd["fields"][0]["offset"] = offset
    with pytest.raises(MalformedMessage) as e:
        wire.decode([t, json.dumps(hd).encode(), p + bytes(16)])
    assert e.value.reason == "misaligned"
    hd["fields"][0]["offset"] = 8  # aligned: decodes
    assert wire.decode([t, json.dumps(hd).encode(), p + bytes(16)])["a"].shape == (2,)


@pytest.mark.parametrize(
    "dtype", [["<f8"], {"x": "<f8"}, ["<f8", "<f8"], {}], ids=["list", "object", "list2", "empty_object"]
)
def test_a_dtype_that_is_a_list_or_an_object_is_rejected_as_unknown_dtype(dtype):
    t, h, p = _valid()
    hd = json.loads(h)
    hd["fields"][0]["dtype"] = dtype
    with pytest.raises(MalformedMessage) as e:
        wire.decode([t, json.dumps(hd).encode(), p])
    assert e.value.reason == "unknown_dtype"


def test_deep_nesting_and_over_long_integers_are_rejected_as_bad_json():
    t, _h, p = _valid()
    for text in (
        _deep(30_000, "list").encode(),
        b'{"v":' + b"9" * 5000 + b"}",
        _deep(10_000, "dict").encode(),
    ):
        with pytest.raises(MalformedMessage) as e:
            wire.decode([t, text, p])
        assert e.value.reason == "bad_json"
