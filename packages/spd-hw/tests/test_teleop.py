"""The whole sim teleop graph, once, with faults injected along the way (module-scoped: one run).

Phases, each ended by what the nodes report (their stats files), not by wall time, so a loaded box stretches
the run instead of thinning the recording:
    >= 3 s   normal teleop, until 120 left-arm samples  -> streams, rates, tracking (episode 1)
    >= 1.5 s malformed command messages from "fuzz"     -> counted, arm keeps tracking (until counted and 60
             garbage CAN frames on the left bus            left-arm samples recorded inside the window)
    then     SIGKILL cam_top                            -> restarted
    +0.5 s   right arm CAN feedback dropped             -> right arm damped then off (lost_feedback)
    on off   SIGKILL leader                             -> left arm damped then off (stale_command)
    +2.5 s   SIGKILL recorder                           -> episode 1 readable up to <= 1 s before; restarted
    then     graph stopped once episode 2 has every stream -> episode 2 COMPLETE, every process exits cleanly
"""

import json
import signal
import time

import numpy as np
import pytest

import spd_data
from spd_hw import _messages as messages
from spd_hw import _wire as wire
from spd_hw._messages import Safety, SimFault
from spd_hw._node import Node
from spd_hw._teleop import SIM_WATCHDOG, SimTeleopConfig, read_node_stats, start_sim_teleop
from spd_hw._watchdog import WatchdogConfig
from spd_sim import joints

MARGIN_S = 1.0
"""Extra time allowed over each documented bound: messaging and scheduling on a loaded 2-core box (the graph
runs ~10 processes on 2 cores; the servo thread then runs below 250 Hz, so 75 cycles take longer than 0.3 s)."""


PHASE_TIMEOUT_S = 90.0
"""Longest wait for one phase's condition: phases end on what the nodes report, not on wall time, so a loaded
box makes the run longer, never the recording thinner."""


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("episodes")
    run_dir = str(tmp_path_factory.mktemp("run"))
    fuzz = Node("fuzz", run_dir)
    fuzz.bind()
    cfg = SimTeleopConfig(
        camera_fps=10.0, extra_command_publishers=("fuzz",), sim_control="fuzz", run_dir=run_dir
    )
    launcher = start_sim_teleop(cfg, out)
    marks = {}

    def stats(name):
        return read_node_stats(run_dir).get(name, {})

    def samples(stream):
        return stats("recorder").get("samples", {}).get(stream, 0)

    def wait(min_s, pred, what, tick=None):
        """At least `min_s`, then until `pred()` (checked every 20 ms, `tick()` run each time)."""
        t0 = time.monotonic()
        while True:
            launcher.poll()
            if tick is not None:
                tick()
            elapsed = time.monotonic() - t0
            if elapsed >= min_s and pred():
                return
            assert elapsed < PHASE_TIMEOUT_S, f"timed out waiting for {what}"
            time.sleep(0.02)

    streams = (
        "command",
        "left_arm",
        "right_arm",
        "left_hand",
        "right_hand",
        "cam_top",
        "cam_left_wrist",
        "cam_right_wrist",
    )
    raw = fuzz._publisher()

    def send_malformed():
        raw.send_multipart([b"command", b"{not json", b""])
        raw.send_multipart(wire.encode("command", 0, time.monotonic_ns(), {"q_rad": np.zeros(3)}))
        raw.send_multipart(
            wire.encode("command", 0, time.monotonic_ns(), {"q_rad": np.zeros(56, np.float32)})
        )
        hdr = {
            "v": 1,
            "topic": "command",
            "seq": 0,
            "t_ns": 0,
            "fields": [{"name": "q_rad", "dtype": "<f8", "shape": [56], "offset": 0}],
        }
        raw.send_multipart([b"command", json.dumps(hdr).encode(), b"\0" * 10])

    def faults_counted():
        # The baseline is the recorder's first stats written after faults_on (its count only grows), so the
        # 60 samples counted past it were all recorded inside the fault window.
        if "left_arm_base" not in marks:
            if samples("left_arm") == marks["left_arm_at_faults_on"]:
                return False
            marks["left_arm_base"] = samples("left_arm")
        arm = stats("left_arm")
        rejects = arm.get("rejects", {})
        return (
            all(rejects.get(k, 0) > 0 for k in ("bad_json", "schema", "byte_length"))
            and arm.get("can_garbage", 0) + arm.get("can_foreign", 0) > 100
            and samples("left_arm") >= marks["left_arm_base"] + 60
        )

    try:
        # Normal teleop: enough of every stream for the rate and tracking tests.
        wait(
            3.0, lambda: samples("left_arm") >= 120 and min(samples(s) for s in streams) >= 6, "normal teleop"
        )
        marks["faults_on"] = time.monotonic_ns()
        marks["left_arm_at_faults_on"] = samples("left_arm")
        fuzz.publish_msg(SimFault.make("garbage_frames", True), topic=SimFault.topic("left"))
        wait(1.5, faults_counted, "malformed commands and garbage frames counted", tick=send_malformed)
        fuzz.publish_msg(SimFault.make("garbage_frames", False), topic=SimFault.topic("left"))
        marks["faults_off"] = time.monotonic_ns()
        marks["cam_kill"] = time.monotonic_ns()
        launcher.send_signal("cam_top", signal.SIGKILL)
        wait(0.5, lambda: True, "settle")
        marks["drop"] = time.monotonic_ns()
        fuzz.publish_msg(SimFault.make("drop_feedback", True), topic=SimFault.topic("right"))
        wait(0.0, lambda: stats("right_arm").get("safety") == "off", "the right arm off (lost feedback)")
        marks["leader_kill"] = time.monotonic_ns()
        launcher.send_signal("leader", signal.SIGKILL)
        wait(0.0, lambda: stats("left_arm").get("safety") == "off", "the left arm off (stale command)")
        # The arm reported OFF; its OFF samples reach the recorder and are flushed within 0.25 s, and a
        # SIGKILLed recorder may lose its last second: 2.5 s more keeps the whole transition in episode 1.
        wait(2.5, lambda: True, "the OFF samples recorded")
        marks["recorder_kill"] = time.monotonic_ns()
        old_pid = launcher.pid("recorder")
        launcher.send_signal("recorder", signal.SIGKILL)

        # The restarted recorder (and the restarted leader) have put samples in every stream.
        def restarted():
            rec = stats("recorder")
            got = rec.get("samples", {})
            return rec.get("pid") != old_pid and len(got) == 8 and min(got.values()) > 0

        wait(0.0, restarted, "the restarted recorder's second episode")
    finally:
        launcher.stop("test over")
        fuzz.close()
    episodes = sorted(p for p in out.iterdir() if p.is_dir())
    return {
        "launcher": launcher,
        "marks": marks,
        "stats": read_node_stats(run_dir),
        "episodes": episodes,
        "run_dir": run_dir,
    }


def _stream(ep, name):
    """The recorded rows of one stream (below `n_rows`, as spd-data reads them: the first episode's files
    were left open by a SIGKILL, so datasets may be allocated past the file's recorded end); the crash-safety
    promise is that no row below `n_rows` is lost."""
    st = spd_data.read_real_stream(ep / f"{name}.h5", expect_stream=name)
    assert st.lost_rows == 0, (ep.name, name, st.lost_rows)
    return {"t_ns": st.t_ns, **st.data}


def test_two_episodes_were_recorded_and_the_first_survived_the_recorder_kill(run):
    assert len(run["episodes"]) == 2
    first, second = run["episodes"]
    assert not (first / "COMPLETE").exists() and (second / "COMPLETE").exists()
    kill = run["marks"]["recorder_kill"]
    for name in ("left_arm", "right_hand", "cam_left_wrist"):  # continuous streams (the leader was down)
        t = _stream(first, name)["t_ns"]
        assert kill - t[-1] <= 1e9, name  # at most one second lost


def test_episode_metadata_names_operator_task_calibration_and_versions(run):
    meta = json.loads((run["episodes"][1] / "episode.json").read_text())
    assert meta["operator"] == "sim" and meta["task"] == "sim_teleop"
    assert meta["calibration"]["arms"]["left"][3]["model"] == "DM4340"
    assert "spd-hw" in meta["software_versions"] and "mujoco" in meta["software_versions"]
    assert meta["stop_ns"] > meta["start_ns"] and meta["error"] is None


def test_spd_data_reads_both_episodes(run):
    first, second = run["episodes"]
    ep1 = spd_data.read_real_episode(first, allow_incomplete=True)
    ep2 = spd_data.read_real_episode(second)
    assert ep2.complete and not ep1.complete
    assert set(ep2.streams) == {
        "cam_top",
        "cam_left_wrist",
        "cam_right_wrist",
        "left_arm",
        "right_arm",
        "left_hand",
        "right_hand",
        "command",
    }


def test_streams_are_recorded_and_never_faster_than_their_rates(run):
    first = run["episodes"][0]
    # Only the load-independent bound is asserted (a rate loop never runs fast); how far a loaded box falls
    # behind is a speed figure (`spd bench hw`, the README's table), not a test.
    expected = {
        "command": 60,
        "left_arm": 120,
        "right_arm": 120,
        "left_hand": 120,
        "right_hand": 120,
        "cam_top": 10,
        "cam_left_wrist": 10,
        "cam_right_wrist": 10,
    }
    t_on = run["marks"]["faults_on"]
    for name, hz in expected.items():
        t = _stream(first, name)["t_ns"]
        t = t[t < t_on]
        assert np.all(np.diff(t) > 0)
        assert len(t) >= 5, (name, len(t))
        rate = (len(t) - 1) / ((t[-1] - t[0]) / 1e9)
        assert rate <= 1.1 * hz, (name, rate)


def test_jpeg_frames_decode_to_224_by_168_images(run):
    from spd_hw._camera import decode_jpeg

    s = _stream(run["episodes"][0], "cam_top")
    img = decode_jpeg(s["jpeg"][len(s["jpeg"]) // 2])
    assert img.shape == (168, 224, 3) and img.std() > 5


def test_the_arm_tracked_the_command(run):
    first = run["episodes"][0]
    arm, cmd = _stream(first, "left_arm"), _stream(first, "command")
    t_on = run["marks"]["faults_on"]
    active = (arm["safety"] == Safety.ACTIVE) & (arm["t_ns"] < t_on)
    assert active.sum() > 30  # enough samples for the RMS below, whatever the box's load
    # Compare with the command the arm had received (its header time is recorded with each state).
    idx = np.searchsorted(cmd["t_ns"], arm["command_t_ns"][active])
    idx = np.clip(idx, 0, len(cmd["t_ns"]) - 1)
    err = arm["q_rad"][active] - cmd["command"][idx][:, joints.LEFT_ARM]
    rms = np.sqrt(np.mean(err[len(err) // 3 :] ** 2))  # after the start-up ramp
    assert rms < 0.08, rms
    assert np.ptp(cmd["command"][:, 1]) > 0.2  # the command actually moved


def test_malformed_messages_and_garbage_frames_were_counted_and_the_arm_kept_tracking(run):
    stats = run["stats"]["left_arm"]
    assert stats["rejects"].get("bad_json", 0) > 0 and stats["rejects"].get("schema", 0) > 0
    assert stats["rejects"].get("byte_length", 0) > 0
    assert stats["can_garbage"] + stats["can_foreign"] > 100
    arm = _stream(run["episodes"][0], "left_arm")
    m = run["marks"]
    window = (arm["t_ns"] > m["faults_on"]) & (arm["t_ns"] < m["faults_off"])
    assert window.sum() > 20 and np.all(arm["safety"][window] == Safety.ACTIVE)  # the fixture waits for 60


def test_lost_can_feedback_makes_the_arm_safe_within_the_bound(run, safe_transition):
    wd = WatchdogConfig(**SIM_WATCHDOG)
    arm = _stream(run["episodes"][0], "right_arm")
    i_damped, i_off = safe_transition(arm, "lost_feedback")
    t_damped, t_off = arm["t_ns"][i_damped], arm["t_ns"][i_off]
    assert t_damped > run["marks"]["drop"]
    assert (t_damped - run["marks"]["drop"]) / 1e9 <= wd.feedback_timeout_s + 1 / 120 + MARGIN_S
    assert (t_off - t_damped) / 1e9 <= wd.damped_hold_s + 1 / 120 + MARGIN_S


def test_stopping_the_leader_makes_the_arm_safe_within_the_bound(run, safe_transition):
    wd = WatchdogConfig(**SIM_WATCHDOG)
    arm = _stream(run["episodes"][0], "left_arm")
    i_damped, i_off = safe_transition(arm, "stale_command")
    last_cmd = arm["command_t_ns"][i_damped]
    assert last_cmd <= run["marks"]["leader_kill"] + 1e8
    t_damped, t_off = arm["t_ns"][i_damped], arm["t_ns"][i_off]
    assert (t_damped - last_cmd) / 1e9 <= wd.command_timeout_s + 1 / 120 + MARGIN_S
    assert (t_off - t_damped) / 1e9 <= wd.damped_hold_s + 1 / 120 + MARGIN_S
    # Safe states are latched: once off, the arm stays off in the rest of the recording.
    assert np.all(arm["safety"][i_off:] == Safety.OFF)


def test_killed_processes_were_restarted_and_nothing_else_crashed(run):
    events = run["launcher"].events
    exits = [(n, w) for _, n, w in events if w.startswith("exited")]
    assert sorted(n for n, _ in exits) == ["cam_top", "leader", "recorder"]
    assert all(w == "exited rc=-9" for _, w in exits)
    started = [n for _, n, w in events if w.startswith("started")]
    for name in ("cam_top", "leader", "recorder"):
        assert started.count(name) == 2
    stopped = {n: w for _, n, w in events if w.startswith("stopped")}
    assert all(w == "stopped rc=0" for w in stopped.values()), stopped
    assert run["launcher"].stop_reason == "test over"
    assert messages.Safety.NAMES[Safety.OFF] == run["stats"]["left_arm"]["safety"]
