"""`spd bench hw --json`: hot-path numbers of the hardware stack, as one JSON object.

    wire_*          round trip over ZeroMQ IPC to an echo process (another OS process, decode + re-encode
                    there, decode here): a 56-D command, and a three-camera 224x168 JPEG set (one message,
                    three fields, JPEGs rendered from spd-sim's cameras). Baseline: the same bytes bounced
                    without encode/decode (`raw`), same sockets, same process pair; the ratio is the cost of
                    the wire format.
    camera_capture_*  the real capture path of one D405 frame (`crop_to_sim`: 848x480 RGB -> the sim camera's
                    224x168 window + area resize) p50/p99; baseline: the straight resize it replaced (`raw`).
    loop_<hz>hz_*   `RateLoop` at 60/120/250 Hz with an empty tick: achieved rate, start jitter p50/p99,
                    overruns.
    can_*           python-can virtual bus: raw frames/s one way (sender thread -> receiver), and the DM
                    driver's servo loop against the emulator (6 motors): achieved servo Hz and frames/s
                    (command + reply), vs the 3000 frames/s that 6 motors at 250 Hz need.
    scene_*         one spd-sim scene (`mugs`) stepped at 480 Hz under a 60 Hz arm sweep: physics steps/s with
                    the model's position servos and with `FollowerActuation` (the real control path), and the
                    cost ratio (follower time / servo time; best of 3, interleaved).

Options: `--quick` (shorter), `--quiet` (no progress on stderr), `--seconds S` per loop-rate measurement,
`--round-trips N` per wire measurement.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import zmq

from spd_hw import _wire as wire
from spd_hw._rate_loop import RateLoop


def _log(quiet: bool, *args) -> None:
    if not quiet:
        print("[bench hw]", *args, file=sys.stderr, flush=True)


def _pct(x_s: list[float]) -> tuple[float, float]:
    a = np.asarray(x_s) * 1e6
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def echo_server(address: str, decode: bool) -> None:
    """Bounce every message back; with `decode`, through wire.decode + wire.encode."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.PAIR)
    sock.connect(address)
    while True:
        frames = sock.recv_multipart(copy=False)
        if len(frames) == 1 and frames[0].bytes == b"quit":
            break
        if decode:
            msg = wire.decode(frames)
            sock.send_multipart(wire.encode(msg.topic, msg.seq, msg.t_ns, msg.fields), copy=False)
        else:
            sock.send_multipart(frames, copy=False)
    sock.close(0)
    ctx.term()


def _round_trips(fields: dict, n: int, decode: bool) -> list[float]:
    tmp = tempfile.mkdtemp(prefix="spd-bench-")
    address = f"ipc://{tmp}/echo.ipc"
    ctx = zmq.Context()
    sock = ctx.socket(zmq.PAIR)
    sock.bind(address)
    code = f"from spd_hw._bench import echo_server; echo_server({address!r}, {decode})"
    proc = subprocess.Popen([sys.executable, "-c", code])
    raw_frames = wire.encode("bench", 0, 0, fields)
    out = []
    try:
        for i in range(n + 20):
            t0 = time.perf_counter()
            if decode:
                sock.send_multipart(wire.encode("bench", i, time.monotonic_ns(), fields), copy=False)
                msg = wire.decode(sock.recv_multipart(copy=False))
                assert msg.seq == i
            else:
                sock.send_multipart(raw_frames, copy=False)
                sock.recv_multipart(copy=False)
            if i >= 20:  # warm-up: connection set-up, first allocations
                out.append(time.perf_counter() - t0)
        sock.send(b"quit")
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        sock.close(0)
        ctx.term()
        for f in os.listdir(tmp):
            os.unlink(os.path.join(tmp, f))
        os.rmdir(tmp)
    return out


def _camera_set() -> dict:
    from spd_hw._camera import SimCamera, encode_jpeg
    from spd_sim import CAMERA_NAMES

    out = {}
    for name in CAMERA_NAMES:
        cam = SimCamera(name)
        rgb, _ = cam.read()
        out[f"cam_{name}"] = encode_jpeg(rgb)
        cam.close()
    return out


def _loop(hz: float, seconds: float) -> dict:
    loop = RateLoop(hz)
    loop.run(lambda: None, lambda: False, max_ticks=int(hz * seconds))
    s = loop.stats()
    return {
        "rate_hz": s.rate_hz,
        "jitter_p50_us": s.jitter_p50_us,
        "jitter_p99_us": s.jitter_p99_us,
        "overruns": s.overruns,
    }


def _can_raw(seconds: float) -> float:
    import can

    tx = can.Bus(interface="virtual", channel="spd-bench-raw")
    rx = can.Bus(interface="virtual", channel="spd-bench-raw")
    n = {"rx": 0}
    stop = threading.Event()

    def receive():
        while not stop.is_set():
            if rx.recv(timeout=0.05) is not None:
                n["rx"] += 1

    t = threading.Thread(target=receive)
    t.start()
    msg = can.Message(arbitration_id=1, data=bytes(8), is_extended_id=False)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(100):
            tx.send(msg)
    sent_time = time.perf_counter() - t0
    time.sleep(0.1)
    stop.set()
    t.join()
    tx.shutdown(), rx.shutdown()
    return n["rx"] / sent_time


def _can_servo(seconds: float) -> dict:
    import can

    from spd_hw import _dm_motor as dm_motor
    from spd_hw._arm_model import arm_model
    from spd_hw._dm_driver import DmArmDriver
    from spd_hw._emulator import DmMotorEmulator

    ch = "spd-bench-servo"
    emu = DmMotorEmulator(
        can.Bus(interface="virtual", channel=ch), dm_motor.YAM_PRO_MOTORS, arm_model("left")
    ).start()
    drv = DmArmDriver(can.Bus(interface="virtual", channel=ch), dm_motor.YAM_PRO_MOTORS)
    drv.enable()
    st = drv.state()
    drv.set_mit(st.q_rad, 0.0, 40.0, 2.0, 0.0)
    c0, s0, r0, t0 = drv.cycles, st.commands_sent, st.replies, time.perf_counter()
    time.sleep(seconds)
    st = drv.state()
    dt = time.perf_counter() - t0
    out = {
        "can_servo_rate_hz": (drv.cycles - c0) / dt,
        "can_servo_frames_per_s": (st.commands_sent - s0 + st.replies - r0) / dt,
        "can_servo_overruns": drv.overruns,
        "can_emulator_steps_per_s": emu.steps / max(dt, 1e-9),
    }
    drv.close()
    emu.stop()
    drv.bus.shutdown(), emu.bus.shutdown()
    return out


def _capture(n: int) -> dict:
    """Per-frame time of the real capture path on a random 848x480 frame, vs the straight resize."""
    import cv2

    import spd_sim
    from spd_hw._camera import crop_to_sim

    sensor = spd_sim.D405_COLOR
    crop = spd_sim.D405.crop_from(sensor)
    frame = np.random.default_rng(0).integers(0, 256, (sensor.height_px, sensor.width_px, 3), np.uint8)
    size = (spd_sim.D405.width_px, spd_sim.D405.height_px)
    out = {}
    for key, fn in (
        ("camera_capture", lambda: crop_to_sim(frame, crop)),
        ("camera_capture_raw", lambda: cv2.resize(frame, size, interpolation=cv2.INTER_AREA)),
    ):
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        out[f"{key}_p50_us"], out[f"{key}_p99_us"] = _pct(times)
    return out


def _scene_actuation(ticks: int, repeats: int = 3) -> dict:
    """Physics steps/s of one scene (`mugs`, seed 0) driven by the position servos and by `FollowerActuation`,
    the same 60 Hz command sweep (arms on a 0.15 rad sine) for `ticks` ticks; best of `repeats`, interleaved."""
    import spd_sim
    from spd_hw._follower_actuation import FollowerActuation

    scenes = {
        "servo": spd_sim.build_scene("mugs", 0),
        "follower": spd_sim.build_scene(
            "mugs", 0, config=spd_sim.SceneConfig(actuation=FollowerActuation.factory())
        ),
    }
    q0 = scenes["servo"].qpos_robot
    arm = np.r_[np.arange(0, 6), np.arange(28, 34)]
    cmds = []
    for t in range(ticks):
        c = q0.copy()
        c[arm] += 0.15 * np.sin(2 * np.pi * 0.5 * t / 60.0)
        cmds.append(c)
    best = {k: float("inf") for k in scenes}
    for _ in range(repeats):
        for name, scene in scenes.items():
            scene.reset()
            t0 = time.perf_counter()
            for c in cmds:
                scene.step(c)
            best[name] = min(best[name], time.perf_counter() - t0)
    steps = ticks * 8
    return {
        "scene_servo_steps_per_s": steps / best["servo"],
        "scene_follower_actuation_steps_per_s": steps / best["follower"],
        "scene_follower_actuation_cost_ratio": best["follower"] / best["servo"],
    }


def run(argv: list[str]) -> dict:
    p = argparse.ArgumentParser(prog="spd bench hw")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--seconds", type=float, default=None)
    p.add_argument("--round-trips", type=int, default=None, help="round trips per wire measurement")
    p.add_argument("--json", action="store_true", help="(from `spd bench hw --json`) same as --quiet")
    args, _unknown = p.parse_known_args(argv)
    q = args.quiet or args.json
    n = args.round_trips or (300 if args.quick else 2000)
    secs = args.seconds or (1.0 if args.quick else 3.0)
    out: dict[str, float | int | str] = {
        "machine": f"{os.cpu_count()}-core CPU",
        "python": sys.version.split()[0],
    }

    _log(q, "wire round trips: 56-D command")
    cmd = {"q_rad": np.zeros(56)}
    raw = _round_trips(cmd, n, decode=False)
    full = _round_trips(cmd, n, decode=True)
    out["wire_command_rtt_p50_us"], out["wire_command_rtt_p99_us"] = _pct(full)
    out["wire_command_raw_rtt_p50_us"], out["wire_command_raw_rtt_p99_us"] = _pct(raw)
    out["wire_command_rtt_ratio_vs_raw_p50"] = (
        out["wire_command_rtt_p50_us"] / out["wire_command_raw_rtt_p50_us"]
    )

    _log(q, "wire round trips: three-camera JPEG set")
    cams = _camera_set()
    out["wire_camera_set_bytes"] = int(sum(a.nbytes for a in cams.values()))
    raw = _round_trips(cams, n // 2, decode=False)
    full = _round_trips(cams, n // 2, decode=True)
    out["wire_camera_set_rtt_p50_us"], out["wire_camera_set_rtt_p99_us"] = _pct(full)
    out["wire_camera_set_raw_rtt_p50_us"], out["wire_camera_set_raw_rtt_p99_us"] = _pct(raw)
    out["wire_camera_set_rtt_ratio_vs_raw_p50"] = (
        out["wire_camera_set_rtt_p50_us"] / out["wire_camera_set_raw_rtt_p50_us"]
    )

    _log(q, "camera capture: D405 frame -> sim camera")
    out.update(_capture(n // 4))
    out["camera_capture_ratio_vs_raw_p50"] = out["camera_capture_p50_us"] / out["camera_capture_raw_p50_us"]

    for hz in (60, 120, 250):
        _log(q, f"loop at {hz} Hz for {secs} s")
        for k, v in _loop(hz, secs).items():
            out[f"loop_{hz}hz_{k}"] = v

    _log(q, "CAN virtual bus")
    out["can_raw_frames_per_s"] = _can_raw(secs)
    out.update(_can_servo(secs))
    out["can_servo_frames_needed_per_s"] = 2 * 6 * 250
    out["can_servo_frames_ratio_vs_needed"] = (
        out["can_servo_frames_per_s"] / out["can_servo_frames_needed_per_s"]
    )

    _log(q, "scene physics: position servos vs FollowerActuation")
    out.update(_scene_actuation(60 if args.quick else 240))
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in out.items()}


if __name__ == "__main__":
    import json

    print(json.dumps(run(sys.argv[1:]), indent=2))
