"""Hostile text messages: any text a client sends is parsed or rejected with `MessageRejected` (counted), never
an exception that closes the connection; a real server keeps serving the same driving connection."""

from __future__ import annotations

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spd_vr._errors import MessageRejected
from spd_vr._messages import MAX_TEXT_BYTES, REJECT_REASONS, decode_client_text


def _deep(depth: int, kind: str) -> str:
    return "[" * depth + "]" * depth if kind == "list" else '{"a":' * depth + "1" + "}" * depth


_hostile = st.one_of(
    st.text(max_size=200),
    st.builds(_deep, st.integers(1, MAX_TEXT_BYTES // 2), st.just("list")),
    st.builds(_deep, st.integers(1, MAX_TEXT_BYTES // 6), st.just("dict")),
    st.integers(1, MAX_TEXT_BYTES).map(lambda n: "9" * n),
    st.builds(
        lambda a: '{"type":"pedal","action":' + a + "}",
        st.sampled_from(["[]", "{}", "null", "1e999", _deep(800, "list")]),
    ),
)


@settings(max_examples=300, deadline=None)
@given(_hostile)
def test_any_client_text_is_parsed_or_rejected_with_a_listed_reason(text):
    try:
        decode_client_text(text)
    except MessageRejected as e:
        assert e.reason in REJECT_REASONS


@pytest.mark.parametrize(
    "text",
    [_deep(2000, "list"), _deep(1200, "list"), '{"type":"pedal","action":' + _deep(1500, "list") + "}"],
)
def test_deep_nesting_is_rejected_as_json(text):
    with pytest.raises(MessageRejected) as e:
        decode_client_text(text)
    assert e.value.reason == "json"


def test_a_server_rejects_and_counts_hostile_text_and_keeps_serving_the_connection(make_server, headset):
    server = make_server(record=False)
    h = headset(server)
    h.pump_until(lambda: h.scene is not None)
    hostile = [
        _deep(2000, "list"),
        _deep(1800, "list"),
        '{"type":"pedal","action":' + _deep(1500, "list") + "}",
    ]
    for text in hostile:
        h.send(text)
    deadline = time.monotonic() + 20
    while server.rejected["json"] < len(hostile):
        assert time.monotonic() < deadline, dict(server.rejected)
        h.pump(0.05)
    h.poses.clear()
    h.pump_until(lambda: len(h.poses) >= 5)  # the same connection is still served
    assert sum(server.rejected.values()) == len(hostile)
    assert server.counters()["clients"] == 1


@pytest.mark.parametrize("host", ["0.0.0.0", "192.168.1.20", "::", ""])
def test_the_viser_debug_view_refuses_any_host_but_localhost(host):
    """Its gizmos drive the robot and Viser checks no token: LAN access is refused (spd collect binds it
    to 127.0.0.1 whatever --host says)."""
    from spd_vr._debug_view import ViserDebugView
    from spd_vr._errors import InvalidConfigError

    with pytest.raises(InvalidConfigError, match=r"binds only to 127\.0\.0\.1"):
        ViserDebugView(None, host=host)


def test_spd_collect_keeps_the_debug_view_on_localhost_when_the_server_is_on_the_lan():
    import inspect

    from spd_vr import _collect_command

    src = inspect.getsource(_collect_command.run)
    assert 'ViserDebugView(sim, host="127.0.0.1"' in src and "host=args.host, port=args.viser_port" not in src
