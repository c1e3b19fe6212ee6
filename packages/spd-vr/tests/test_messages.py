"""Wire messages: round trips, rejection of malformed frames, and the JS end kept in sync."""

import hashlib
import re
from pathlib import Path

import numpy as np
import pytest

from spd_vr import _messages as m
from spd_vr._errors import MessageRejected
from spd_vr._pedal import PedalKeys

CLIENT = Path(__file__).resolve().parents[1] / "client"
STATIC = Path(__file__).resolve().parents[1] / "src" / "spd_vr" / "static"


def _hands(seed: int = 0) -> m.HandsMessage:
    rng = np.random.default_rng(seed)
    joints = {}
    for side in m.HAND_SIDES:
        j = np.zeros((25, 7), dtype=np.float32)
        j[:, :3] = rng.uniform(-1, 1, (25, 3))
        q = rng.normal(size=(25, 4))
        j[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
        joints[side] = j
    head = np.array([0, 1.6, 0, 0, 0, 0, 1], dtype=np.float32)
    return m.HandsMessage(seq=42, client_time_ms=1234.5, head=head, joints=joints)


def test_hands_message_round_trips_and_has_the_documented_size():
    msg = _hands()
    buf = msg.encode()
    assert len(buf) == m.HANDS_BYTES == 1444
    back = m.HandsMessage.decode(buf)
    assert back.seq == 42 and back.client_time_ms == 1234.5
    for side in m.HAND_SIDES:
        np.testing.assert_array_equal(back.joints[side], msg.joints[side])
    np.testing.assert_array_equal(back.head, msg.head)
    p, _q = back.wrist("right")
    np.testing.assert_array_equal(p, msg.joints["right"][0, :3])
    assert back.keypoints_m("left").shape == (25, 3)


def test_untracked_hand_decodes_as_none():
    msg = _hands()
    msg = m.HandsMessage(1, 0.0, None, {"left": None, "right": msg.joints["right"]})
    back = m.HandsMessage.decode(msg.encode())
    assert back.head is None and back.joints["left"] is None and back.joints["right"] is not None
    assert back.wrist("left") is None and back.keypoints_m("left") is None


@pytest.mark.parametrize(
    ("mutate", "reason"),
    [
        (lambda b: b[:-4], "size"),
        (lambda b: b + b"\0", "size"),
        (lambda b: b"", "size"),
        (lambda b: bytes([m.MsgType.POSES]) + b[1:], "type"),
        (lambda b: b[:1] + bytes([0x80]) + b[2:], "type"),
    ],
)
def test_malformed_hands_frames_are_rejected_with_a_reason(mutate, reason):
    with pytest.raises(MessageRejected) as e:
        m.HandsMessage.decode(mutate(_hands().encode()))
    assert e.value.reason == reason and reason in m.REJECT_REASONS


def test_nan_position_or_non_unit_quaternion_or_far_position_is_rejected():
    msg = _hands()
    for value, col, reason in ((np.nan, 0, "nonfinite"), (np.inf, 5, "nonfinite"), (50.0, 1, "range")):
        bad = {k: v.copy() for k, v in msg.joints.items()}
        bad["left"][3, col] = value
        with pytest.raises(MessageRejected) as e:
            m.HandsMessage.decode(m.HandsMessage(1, 0.0, msg.head, bad).encode())
        assert e.value.reason == reason
    bad = {k: v.copy() for k, v in msg.joints.items()}
    bad["right"][0, 3:] = [0, 0, 0, 2.0]
    with pytest.raises(MessageRejected) as e:
        m.HandsMessage.decode(m.HandsMessage(1, 0.0, msg.head, bad).encode())
    assert e.value.reason == "quaternion"


def test_nan_in_an_untracked_hand_is_ignored():
    msg = _hands()
    garbage = np.full((25, 7), np.nan, dtype=np.float32)
    buf = bytearray(
        m.HandsMessage(1, 0.0, msg.head, {"left": garbage, "right": msg.joints["right"]}).encode()
    )
    buf[1] = int(m.HandFlags.HEAD | m.HandFlags.RIGHT)  # left not tracked: its floats are not looked at
    assert m.HandsMessage.decode(bytes(buf)).joints["left"] is None


def test_mesh_and_poses_round_trip_with_compact_indices():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(10, 3)).astype(np.float32)
    f = rng.integers(0, 10, (7, 3))
    parts = (m.MeshPart(4, -1, (10, 20, 30, 255)), m.MeshPart(3, 5, (200, 100, 50, 128)))
    buf = m.MeshMessage(3, 17, v, f, parts).encode()
    assert len(buf) == m.MESH_HEADER.size + 10 * 12 + 2 * m.MESH_PART.size + 7 * 3 * 2  # uint16 indices
    back = m.MeshMessage.decode(buf)
    assert (back.scene_gen, back.body_id, back.parts, back.uv) == (3, 17, parts, None)
    np.testing.assert_array_equal(back.vertices_m, v)
    np.testing.assert_array_equal(back.faces, f)
    uv = rng.uniform(size=(10, 2)).astype(np.float32)
    back = m.MeshMessage.decode(m.MeshMessage(3, 17, v, f, parts, uv).encode())
    np.testing.assert_array_equal(back.uv, uv)
    with pytest.raises(ValueError, match="parts cover 4 faces of 7"):
        m.MeshMessage(3, 17, v, f, parts[:1]).encode()
    img = rng.integers(0, 255, (12, 4, 4), dtype=np.uint8)
    tex = m.TextureMessage.decode(m.TextureMessage(3, 5, m.TextureKind.CUBE, img).encode())
    assert (tex.scene_gen, tex.texture_id, tex.kind) == (3, 5, m.TextureKind.CUBE)
    np.testing.assert_array_equal(tex.rgba, img)
    xpos, xquat = rng.normal(size=(5, 3)), rng.normal(size=(5, 4))
    buf = m.PosesMessage.encode_arrays(2, 99, 7, 1.25, int(m.PoseFlags.PAUSED), xpos, xquat)
    assert len(buf) == m.POSES_HEADER.size + 5 * 28
    p = m.PosesMessage.decode(buf)
    assert (p.scene_gen, p.tick, p.hand_seq, p.sim_time_s, p.flags) == (2, 99, 7, 1.25, 1)
    np.testing.assert_allclose(p.poses[:, :3], xpos, rtol=1e-6)
    np.testing.assert_allclose(p.poses[:, 3:], xquat, rtol=1e-6)  # w-x-y-z kept as is


def test_client_text_messages_are_validated():
    assert m.decode_client_text('{"type":"pedal","action":"pause"}') == m.PedalPress("pause")
    for text, reason in (
        ("not json", "json"),
        ("[1,2]", "unknown_message"),
        ('{"type":"teleport"}', "unknown_message"),
        ('{"type":"pedal","action":"explode"}', "bad_action"),
        ('{"type":"pedal","action":"' + "x" * 5000 + '"}', "too_long"),
    ):
        with pytest.raises(MessageRejected) as e:
            m.decode_client_text(text)
        assert e.value.reason == reason


def test_generated_js_constants_match_messages_py():
    path = CLIENT / "src" / "protocol.generated.js"
    assert path.read_text() == m.js_constants(), "run `python -m spd_vr._messages` and rebuild the client"


def test_js_pedal_keys_match_python_pedal_keys():
    text = (CLIENT / "src" / "keys.js").read_text()
    keys = PedalKeys()
    for action in m.CONTROL_ACTIONS:
        found = re.search(rf"{action}: \[([^\]]*)\]", text)
        assert found, action
        js_keys = tuple(re.findall(r"'([^']*)'", found.group(1)))
        assert js_keys == getattr(keys, action)


def test_shipped_bundle_is_built_from_the_current_client_sources():
    digest = hashlib.sha256()
    for p in sorted((CLIENT / "src").iterdir(), key=lambda p: p.name):
        digest.update(p.name.encode())
        digest.update(p.read_bytes())
    first_line = (STATIC / "app.js").read_text().splitlines()[0]
    assert digest.hexdigest() in first_line, "client/src changed: run `npm run build` in client/ and commit"
    html = (STATIC / "index.html").read_text()
    assert 'src="app.js"' in html and "http" not in html.replace("http-equiv", "")  # no CDN
