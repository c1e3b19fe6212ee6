"""Protocol tests: a real server (sim + I/O threads) and a Python WebSocket client standing in for the headset."""

import json
import time
import urllib.error
import urllib.request

import mujoco
import numpy as np

from spd_retarget import SyntheticOperator
from spd_sim import PALM_BODIES
from spd_vr._hand_stream import synthetic_message
from spd_vr._messages import HANDS_BYTES, HandsMessage, MeshMessage, MsgType, PoseFlags


def _tick(server, n: int = 1) -> None:
    """Run `n` sim ticks on this thread (servers started with start_sim=False) and broadcast them."""
    for _ in range(n):
        server.sim.on_tick(server.sim.tick())


def _get(server, path: str) -> tuple[int, bytes, str]:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{server.port}{path}", timeout=20) as r:
            return r.status, r.read(), r.headers.get("Content-Type", "")
    except urllib.error.HTTPError as e:
        return e.code, e.read(), e.headers.get("Content-Type", "")


def _stream(h, operator, seconds: float, seq0: int = 1, lift_m_per_s: float = 0.0) -> int:
    """Send synthetic hands at ~60 Hz for `seconds` (right wrist rising by `lift_m_per_s`), reading meanwhile."""
    seq = seq0
    t0 = time.monotonic()
    while (t := time.monotonic() - t0) < seconds:
        msg = synthetic_message(operator, seq, t)
        if lift_m_per_s:
            j = msg.joints["right"].copy()
            j[:, 1] += lift_m_per_s * t  # WebXR +y is up
            msg = HandsMessage(msg.seq, msg.client_time_ms, msg.head, {**msg.joints, "right": j})
        h.send(msg.encode())
        seq += 1
        h.pump(1 / 60)
    return seq


def _body_index(h, name: str) -> int:
    return next(i for i, b in enumerate(h.scene["bodies"]) if b["name"] == name)


def test_meshes_of_every_body_arrive_then_poses_stream_at_60_hz(make_server, headset):
    server = make_server()
    h = headset(server)
    h.pump_until(lambda: h.scene is not None and len(h.meshes) == len(h.scene["bodies"]))
    assert h.scene["can_drive"] and h.scene["prompt"] and h.scene["target_duration_s"] > 0
    ids = {b["id"] for b in h.scene["bodies"]}
    assert set(h.meshes) == ids and 0 in ids  # the world body (table) too
    for buf in h.meshes.values():
        mesh = MeshMessage.decode(buf)
        assert len(mesh.vertices_m) > 0 and mesh.faces.max() < len(mesh.vertices_m)
    robot = [b for b in h.scene["bodies"] if b["name"].startswith("right_link")]
    alpha = MeshMessage.decode(h.meshes[robot[0]["id"]]).colors_rgba[:, 3]
    assert np.all(alpha < 255)  # translucent arms in the headset
    h.poses.clear()
    h.pump(1.0)
    assert len(h.poses) >= 30  # nominal 60 Hz, generous bound on a shared 2-core machine
    assert all(p.poses.shape == (len(ids), 7) for p in h.poses)
    ticks = [p.tick for p in h.poses]
    assert ticks == sorted(ticks) and h.poses[-1].sim_time_s > h.poses[0].sim_time_s
    q = h.poses[-1].poses[:, 3:]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-5)  # w-x-y-z unit quaternions


def test_hand_poses_move_the_simulated_robot(make_server, headset):
    server = make_server()
    h = headset(server)
    h.pump_until(lambda: h.scene is not None and len(h.poses) > 5)
    palm = _body_index(h, PALM_BODIES["right"])
    left_palm = _body_index(h, PALM_BODIES["left"])
    z0 = h.poses[-1].poses[palm, 2]
    q0 = server.sim.last_command.copy()
    _stream(h, SyntheticOperator(), 2.0, lift_m_per_s=0.06)
    h.pump(0.5)
    q1 = server.sim.last_command.copy()
    assert np.abs(q1[28:34] - q0[28:34]).max() > 0.02  # right arm targets moved
    assert np.abs(q1[34:56] - q0[34:56]).max() > 0.05  # right fingers too (synthetic poses cycle)
    z1 = h.poses[-1].poses[palm, 2]
    assert z1 - z0 > 0.04  # hand raised in WebXR (+y) -> robot hand raised in MuJoCo (+z)
    assert server.counters()["hands_received"] >= 60 and not server.rejected
    assert h.poses[-1].hand_seq > 0  # the applied frame is echoed
    assert np.isfinite(h.poses[-1].poses[left_palm]).all()


def test_a_silent_client_freezes_the_targets_and_the_server_keeps_running(make_server, headset):
    server = make_server()
    h = headset(server)
    h.pump_until(lambda: h.scene is not None)
    _stream(h, SyntheticOperator(), 0.6)
    h.pump(0.6)  # longer than hand_timeout_s (0.25 s): the last frame is stale now
    q1, t1 = server.sim.last_command.copy(), server.sim.tick_count
    h.poses.clear()
    h.pump(0.6)
    np.testing.assert_array_equal(server.sim.last_command, q1)
    assert server.sim.tick_count - t1 >= 15 and len(h.poses) >= 15


def test_a_client_reconnects_cleanly(make_server, headset):
    server = make_server()
    a = headset(server)
    a.pump_until(lambda: a.scene is not None and len(a.meshes) == len(a.scene["bodies"]))
    a.close()
    b = headset(server)
    b.pump_until(lambda: b.scene is not None and len(b.meshes) == len(b.scene["bodies"]) and b.poses)
    seq = _stream(b, SyntheticOperator(), 0.5, seq0=1000)
    b.pump_until(lambda: b.poses[-1].hand_seq >= 1000)
    assert b.poses[-1].hand_seq < seq
    assert server.counters()["connections_total"] == 2 and server.counters()["clients"] == 1


def test_malformed_messages_are_rejected_and_counted_without_disturbing_the_sim(make_server, headset):
    server = make_server(record=False, start_sim=False)
    reference = make_server(record=False, start_sim=False)  # same seed, no client at all
    h = headset(server)
    _tick(server)
    h.pump_until(lambda: h.scene is not None and h.poses)
    good = synthetic_message(SyntheticOperator(), 1, 0.0).encode()
    nan = bytearray(good)
    nan[20:24] = np.float32(np.nan).tobytes()
    bad_type = bytes([MsgType.POSES]) + good[1:]
    far = HandsMessage.decode(good)
    far.joints["left"][2, 0] = 99.0
    garbage = [
        good[:-1],
        good + b"\x00",
        b"\xff" * 7,
        bytes(nan),
        bad_type,
        far.encode(),
        "hello",
        '{"type": "pedal", "action": "self_destruct"}',
        '{"type": "teleport", "x": 1}',
        "[]",
    ]
    for msg in garbage:
        h.send(msg)
    deadline = time.monotonic() + 20
    while sum(server.rejected.values()) < len(garbage):
        assert time.monotonic() < deadline, dict(server.rejected)
        time.sleep(0.02)
    assert server.rejected == {
        "size": 3,
        "nonfinite": 1,
        "type": 1,
        "range": 1,
        "json": 1,
        "bad_action": 1,
        "unknown_message": 2,
    }
    _tick(server, 30)
    _tick(reference, 31)
    np.testing.assert_array_equal(
        server.sim.collection.scene.get_state(), reference.sim.collection.scene.get_state()
    )
    h.poses.clear()
    _tick(server, 3)
    h.pump_until(lambda: len(h.poses) >= 3)  # the connection is still up


def test_without_the_token_a_client_may_watch_but_not_drive(make_server, headset):
    server = make_server(host="127.0.0.1")
    watcher = headset(server, token="wrong")
    watcher.pump_until(lambda: watcher.scene is not None and watcher.poses)
    assert watcher.scene["can_drive"] is False
    assert any(c["kind"] == "view_only" for c in watcher.cues)
    watcher.send(synthetic_message(SyntheticOperator(), 1, 0.0).encode())
    watcher.send('{"type":"pedal","action":"skip"}')
    deadline = time.monotonic() + 20
    while server.rejected["unauthorized"] < 2:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert server.hands_received == 0 and server.sim.collection.episode == 1
    assert _get(server, "/pedal/pause")[0] == 403
    assert _get(server, "/pedal/pause?token=nope")[0] == 403
    assert _get(server, f"/pedal/explode?token={server.token}")[0] == 404


def test_pedal_over_websocket_and_http_pauses_and_resumes(make_server, headset):
    server = make_server()
    h = headset(server)
    h.pump_until(lambda: h.scene is not None and h.poses)
    h.send('{"type":"pedal","action":"pause"}')
    h.pump_until(lambda: any(c["kind"] == "paused" for c in h.cues))
    h.poses.clear()
    h.pump(0.3)
    assert all(p.flags & PoseFlags.PAUSED for p in h.poses)
    assert len({p.sim_time_s for p in h.poses}) == 1  # frozen while paused, still streaming
    status, body, _ctype = _get(server, f"/pedal/pause?token={server.token}")  # paused: pause = resume
    assert status == 200 and json.loads(body) == {"cue": "resumed", "text": "Resumed", "accepted": True}
    h.poses.clear()
    h.pump(0.3)
    assert not h.poses[-1].flags & PoseFlags.PAUSED and h.poses[-1].sim_time_s > h.poses[0].sim_time_s
    status, body, _ = _get(server, f"/pedal/checkpoint?token={server.token}")
    assert json.loads(body)["cue"] == "checkpoint"


def test_checkpoint_is_refused_with_a_cue_while_a_hand_touches_an_object(make_server, headset):
    server = make_server(start_sim=False)
    h = headset(server)
    _tick(server)
    h.pump_until(lambda: h.scene is not None and h.poses)
    scene = server.sim.collection.scene
    m, d = scene.model, scene.data
    palm = m.body(PALM_BODIES["left"]).id
    geom = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == palm and m.geom_contype[g])
    adr = m.jnt_qposadr[m.body(scene.objects[0].body).jntadr[0]]
    d.qpos[adr : adr + 3] = d.geom_xpos[geom]
    mujoco.mj_forward(m, d)
    future = server.sim.submit_action("checkpoint")
    _tick(server)
    assert future.result(timeout=5).cue == "checkpoint_refused"
    h.pump_until(lambda: any(c["kind"] == "checkpoint_refused" for c in h.cues))
    assert "left hand" in h.cues[-1]["text"]
    h.pump_until(lambda: h.poses[-1].flags & PoseFlags.LEFT_CONTACT)
    assert len(server.sim.collection.checkpoints) == 1


def test_skip_resets_to_a_new_task_and_resends_the_scene(make_server, headset, tmp_path):
    server = make_server()
    h = headset(server)
    h.pump_until(lambda: h.scene is not None and len(h.meshes) == len(h.scene["bodies"]))
    gen = h.scene["scene_gen"]
    h.pump(0.3)
    status, body, _ = _get(server, f"/pedal/skip?token={server.token}")
    assert status == 200 and json.loads(body)["cue"] == "skip"
    h.pump_until(lambda: h.scene["scene_gen"] == gen + 1 and len(h.meshes) == len(h.scene["bodies"]))
    h.pump_until(lambda: h.poses[-1].scene_gen == gen + 1)
    assert any(c["kind"] == "new_task" for c in h.cues)
    assert len(list((tmp_path / "episodes" / "skipped").glob("*.h5"))) == 1


def test_http_serves_the_client_and_only_the_shipped_files(make_server):
    # ticks run here, not on the sim thread: /status must count exactly them (a started loop may not have
    # ticked yet on a loaded machine: CI's failure in the isolated spd-vr install)
    server = make_server(record=False, start_sim=False)
    status, body, ctype = _get(server, "/")
    assert status == 200 and b"app.js" in body and ctype.startswith("text/html")
    status, body, ctype = _get(server, "/app.js")
    assert status == 200 and ctype.startswith("text/javascript") and len(body) > 100_000
    assert _get(server, "/../pyproject.toml")[0] == 404 and _get(server, "/server.py")[0] == 404
    assert json.loads(_get(server, "/status")[1])["ticks"] == 0
    _tick(server, 3)
    status, body, _ = _get(server, "/status")
    counters = json.loads(body)
    assert status == 200 and counters["ticks"] == 3 and counters["status"]["episode"] == 1
    assert HANDS_BYTES == 1444
