"""Hostile messages over real ZeroMQ IPC to running processes: an emulated arm node and the recorder.

A test node publishes `command` to both. It sends a burst of malformed messages (wrong frame counts, bad
JSON, deep nesting, over-long integers, dtypes that are lists or objects, misaligned or overlapping fields,
oversized frames, random bytes), then commands that are valid on the wire but off the schema (wrong shape,
wrong dtype, NaN, inf), interleaved with good commands. Both processes must stay alive (no exit, no restart)
and count every malformed message; the recorder records exactly the good commands and, stopped cleanly,
marks the episode COMPLETE. A recorder that crashes never does."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from spd_hw import _wire as wire
from spd_hw._launcher import GraphConfig, Launcher, ProcessSpec
from spd_hw._messages import JointCommand
from spd_hw._node import Node

BURST = 200


def _hostile_frames(rng: np.random.Generator) -> list[list[bytes]]:
    t, h, p = wire.encode("command", 1, time.monotonic_ns(), {"q_rad": np.zeros(56)})
    hd = json.loads(h)

    def header(**change) -> bytes:
        d = json.loads(h)
        fields = change.pop("field", None)
        if fields:
            d["fields"][0].update(fields)
        d.update(change)
        return json.dumps(d).encode()

    fixed = [
        [t, h],
        [t, h, p, b"x"],
        [t, b"{not json", p],
        [t, b"[" * 20_000 + b"]" * 20_000, p],
        [t, b'{"v":' + b"7" * 5000 + b"}", p],
        [t, header(field={"dtype": ["<f8"]}), p],
        [t, header(field={"dtype": {"a": 1}}), p],
        [t, header(field={"offset": 4}), p + bytes(8)],
        [t, header(field={"shape": [57]}), p],
        [t, header(field={"shape": [-1]}), p],
        [t, header(v=2), p],
        [t, header(seq="x"), p],
        [t, b" " * (wire.MAX_HEADER_BYTES + 1), p],
        [t, h, p[:100]],
        [b"command", json.dumps({**hd, "topic": "other"}).encode(), p],
    ]
    out = list(fixed)
    while len(out) < BURST:
        k = int(rng.integers(3))
        if k == 0:
            out.append([t, rng.bytes(int(rng.integers(0, 200))), rng.bytes(int(rng.integers(0, 500)))])
        elif k == 1:
            raw = bytearray(h)
            for _ in range(int(rng.integers(1, 6))):
                raw[int(rng.integers(len(raw)))] = int(rng.integers(32, 127))
            frames = [t, bytes(raw), p]
            try:
                wire.decode(frames)
                continue  # the mutation happened to keep it valid: not part of the malformed burst
            except Exception:
                out.append(frames)
        else:
            out.append([t] * int(rng.choice([1, 2, 4, 5])))
    return out


def _off_schema(seq: int) -> list[list[bytes]]:
    now = time.monotonic_ns()
    return [
        wire.encode("command", seq, now + 1, {"q_rad": np.zeros(55)}),
        wire.encode("command", seq + 1, now + 2, {"q_rad": np.zeros(56, np.float32)}),
        wire.encode("command", seq + 2, now + 3, {"q_rad": np.full(56, np.nan)}),
        wire.encode("command", seq + 3, now + 4, {"q_rad": np.r_[np.zeros(55), np.inf]}),
        wire.encode("command", seq + 4, now + 5, {"other": np.zeros(56)}),
    ]


def _stats(run_dir, name: str) -> dict:
    try:
        return json.loads((run_dir / f"{name}.stats.json").read_text())
    except (OSError, ValueError):
        return {}


def test_a_burst_of_malformed_messages_leaves_the_arm_and_the_recorder_running_and_counted(
    tmp_path, wait_until
):
    run_dir, root = tmp_path / "run", tmp_path / "episodes"
    run_dir.mkdir()
    ctrl = Node("ctrl", run_dir)
    ctrl.bind()
    graph = GraphConfig(
        str(run_dir),
        [
            ProcessSpec(
                "recorder",
                "recorder",
                {
                    "root": str(root),
                    "sources": {"command": "ctrl"},
                    "auto_start": True,
                    "min_free_bytes": 0,
                    "episode_id": "burst",
                },
                on_exit="ignore",
                stop_order=2,
            ),
            ProcessSpec(
                "left_arm",
                "arm",
                {
                    "side": "left",
                    "backend": "emulated",
                    "leader": ["ctrl"],
                    "watchdog": {"command_timeout_s": 5.0, "feedback_timeout_s": 1.0},
                },
                on_exit="ignore",
            ),
        ],
    )
    launcher = Launcher(graph)
    launcher.start()
    pub = ctrl._publisher()
    rng = np.random.default_rng(14)
    good = 0
    q_home = np.zeros(56)

    def send_good() -> None:
        nonlocal good
        ctrl.publish_msg(JointCommand(q_home.copy()))
        good += 1

    try:
        time.sleep(0.5)  # subscriptions connected
        for _ in range(10):
            send_good()
            time.sleep(0.02)
        burst = _hostile_frames(rng)
        for frames in burst:
            pub.send_multipart(frames)
        time.sleep(0.3)
        for _ in range(10):
            send_good()
            time.sleep(0.02)
        off = _off_schema(10**6)
        for frames in off:
            pub.send_multipart(frames)
            time.sleep(0.05)  # each the arm's newest command when it ticks
        for _ in range(10):
            send_good()
            time.sleep(0.02)

        def counted(name: str) -> int:
            return sum(_stats(run_dir, name).get("rejects", {}).values())

        assert wait_until(lambda: counted("recorder") >= len(burst) + len(off), 30), _stats(
            run_dir, "recorder"
        )
        assert wait_until(lambda: counted("left_arm") >= len(burst), 30), _stats(run_dir, "left_arm")
        time.sleep(1.2)  # one more stats period: nothing counted twice
        rec_stats, arm_stats = _stats(run_dir, "recorder"), _stats(run_dir, "left_arm")
        assert counted("recorder") == len(burst) + len(off), rec_stats["rejects"]
        # The arm sees only its newest command per tick, so each off-schema command it judged is counted once.
        assert len(burst) <= counted("left_arm") <= len(burst) + len(off), arm_stats["rejects"]
        assert arm_stats["safety"] == "active" and arm_stats["servo_fault"] == ""
        for child in launcher.children.values():
            assert child.proc.poll() is None, f"{child.spec.name} exited"
        assert not [e for e in launcher.events if "exit" in e[2] or "restart" in e[2]], launcher.events
    finally:
        launcher.stop("test over")
        ctrl.close()
    ep = root / "burst"
    assert (ep / "COMPLETE").exists()  # a clean stop after the burst
    meta = json.loads((ep / "episode.json").read_text())
    assert meta["samples"]["command"] == good and meta["error"] is None


_CRASHING_RECORDER = """
import sys
from spd_hw import _recorder
from spd_hw._launcher import GraphConfig
from spd_hw._node_settings import RecorderSettings

calls = {"n": 0}
real = _recorder._sample

def crash_on_the_5th(stream, msg):
    calls["n"] += 1
    if calls["n"] == 5:
        raise RuntimeError("recorder bug")
    return real(stream, msg)

_recorder._sample = crash_on_the_5th
settings = RecorderSettings(root=sys.argv[2], sources={"command": "ctrl"}, auto_start=True, min_free_bytes=0,
                            episode_id="crash")
sys.exit(_recorder.run_recorder_node("recorder", settings, GraphConfig(sys.argv[1], [])))
"""


def test_a_recorder_that_crashes_never_marks_its_episode_complete(tmp_path, wait_until):
    run_dir, root = tmp_path / "run", tmp_path / "episodes"
    run_dir.mkdir()
    ctrl = Node("ctrl", run_dir)
    ctrl.bind()
    proc = subprocess.Popen(
        [sys.executable, "-c", _CRASHING_RECORDER, str(run_dir), str(root)],
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        stderr=subprocess.PIPE,
    )
    try:
        assert wait_until(lambda: (root / "crash").exists(), 60)
        time.sleep(0.5)
        for _ in range(200):
            ctrl.publish_msg(JointCommand(np.zeros(56)))
            if proc.poll() is not None:
                break
            time.sleep(0.01)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        ctrl.close()
    assert proc.returncode != 0
    assert b"recorder bug" in proc.stderr.read()
    assert not (root / "crash" / "COMPLETE").exists()
