"""`spd bench vr --json`: the collection server's hot path, per scene, on this machine.

For each scene, a real server (sim thread + I/O thread) runs in real time with a loopback WebSocket client
standing in for the headset: it streams synthetic hand frames at 60 Hz and reads every pose frame. Reported:

    tick_ms_p50 / p99 / max  one 60 Hz tick on the sim thread: pedal actions, retargeting (wrist + hand IK),
                             contacts, the episode row (queued to the spd-data writer thread, real file),
                             8 physics steps at 480 Hz, POSES encoding and hand-off to the I/O thread; the
                             last `--seconds` of ticks (client start-up left out); wall time, so it includes
                             time lost to other processes on a shared machine
    tick_cpu_ms_p50 / p99    the same ticks in sim-thread CPU time (what the tick itself costs)
    retarget_ms_p50          spd-retarget's time per applied frame (on the retarget thread by default:
                             `SimLoopConfig.retarget_thread`, then not part of the tick)
    retarget_plan_ms_p50/p99 each plan of the retarget thread (wall; `_cpu_ms_p99`: its CPU time);
                             retarget_late: ticks whose plan was not ready (they held the robot);
                             rows_recorded: episode rows queued to the writer
    pose_frame_bytes         one POSES message;  mesh_bytes: all MESH messages of the scene (sent once)
    latency_ms_p50 / p99     loopback: a HANDS frame sent -> the first POSES frame whose hand_seq shows it was
                             applied (includes waiting for the next tick: up to 16.7 ms by design)
    pose_rate_hz             pose frames received per second;  ticks_late: ticks that overran their slot
                             while the client streamed
    hand_contact_fraction    pose frames (after the first second) whose contact flags show a hand touching an
                             object: the stand-in headset's right hand pushes one object
                             (`spd_vr._push_operator.PushOperator`: a Jenga tower's middle brick from the
                             side; tall objects from the side at mid-height; flat ones pressed from above and
                             slid); `--no-push`: the
                             synthetic operator's hands in the air. Jenga: one entry per task layout
The sim thread runs under SCHED_FIFO priority 10 as in `spd collect` (`--rt-priority 0`: normal scheduling;
see `SimLoopConfig.realtime_priority`). `--baseline`: each entry first runs with `BASELINE_LOOP` (the loop
before the retarget thread: retargeting inside the tick, no GC freeze, Python's 5 ms GIL switch interval),
reported under the entry's "baseline" key, measured back to back in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from spd_retarget import Retargeter, SyntheticOperator
from spd_sim import scene_names, tasks
from spd_vr._collection_session import Collection, CollectionConfig
from spd_vr._hand_stream import synthetic_message
from spd_vr._messages import MsgType, PoseFlags, PosesMessage
from spd_vr._push_operator import PushOperator
from spd_vr._server import ServerConfig, SimServer
from spd_vr._sim_loop import SimLoop, SimLoopConfig

BASELINE_LOOP = SimLoopConfig(retarget_thread=False, freeze_gc=False, gil_switch_interval_s=None)
"""The sim loop as it was before issue 18's changes (`--baseline`)."""
BASELINE_KEYS = (
    "hand_contact_fraction",
    "tick_ms_p50",
    "tick_ms_p99",
    "tick_ms_max",
    "tick_cpu_ms_p50",
    "tick_cpu_ms_p99",
    "retarget_ms_p50",
    "ticks_late",
    "latency_ms_p50",
    "latency_ms_p99",
    "pose_rate_hz",
)
WARMUP_S = 1.0
"""Client time left out of the contact figure (the first second: start-up, as for the tick times)."""


def _client(url: str, duration_s: float, result: dict, task: str | None = None, seed: int = 0) -> None:
    from websockets.sync.client import connect

    operator = SyntheticOperator()
    pusher = PushOperator(task, seed) if task else None
    sent: dict[int, float] = {}
    latencies, frames, sizes = [], 0, []
    contact_frames, counted_frames = 0, 0
    with connect(url, compression=None, max_size=None) as ws:
        t0 = time.monotonic()
        next_send = t0
        seq = 0
        pending_min = 1
        while time.monotonic() - t0 < duration_s:
            now = time.monotonic()
            if now >= next_send:
                seq += 1
                t_s = now - t0
                message = pusher.message(seq, t_s) if pusher else synthetic_message(operator, seq, t_s)
                ws.send(message.encode())
                sent[seq] = time.monotonic()
                next_send += 1.0 / 60.0
            try:
                msg = ws.recv(timeout=max(0.0, next_send - time.monotonic()))
            except TimeoutError:
                continue
            if isinstance(msg, bytes) and msg[0] == MsgType.POSES:
                recv_t = time.monotonic()
                frames += 1
                sizes.append(len(msg))
                poses = PosesMessage.decode(msg)
                applied = poses.hand_seq
                if recv_t - t0 >= WARMUP_S:
                    counted_frames += 1
                    contact_frames += bool(poses.flags & (PoseFlags.LEFT_CONTACT | PoseFlags.RIGHT_CONTACT))
                while pending_min <= applied:
                    if pending_min in sent:
                        latencies.append(1e3 * (recv_t - sent.pop(pending_min)))
                    pending_min += 1
        result.update(
            latencies_ms=latencies,
            frames=frames,
            frame_bytes=sizes,
            seconds=time.monotonic() - t0,
            hand_contact_fraction=contact_frames / max(1, counted_frames),
        )


def bench_tasks(scene: str) -> list[str]:
    """The tasks benched for a scene: its first task; for Jenga one task per distinct layout (the tower
    first: the heaviest)."""
    names = tasks.list_tasks(scene)
    if scene != "jenga":
        return names[:1]
    chosen: list[str] = []
    layouts: list[dict] = []
    for name in sorted(names, key=lambda n: tasks.get(n).options.get("layout") != "tower"):
        options = tasks.get(name).options
        if options not in layouts:
            layouts.append(options)
            chosen.append(name)
    return chosen


def bench_scene(
    scene: str,
    seconds: float,
    retargeter: Retargeter,
    out_dir: Path,
    rt_priority: int | None = None,
    task: str | None = None,
    push: bool = True,
    loop: SimLoopConfig = SimLoopConfig(),
) -> dict:
    """One scene's task (default its first) served in real time; with `push` the stand-in headset's right
    hand pushes an object (`PushOperator`), else it streams the synthetic operator (hands in the air).
    `loop`: the sim loop's settings (its `realtime_priority` is replaced by `rt_priority`)."""
    task = task or tasks.list_tasks(scene)[0]
    collection = Collection(CollectionConfig(scene=scene, task=task, out_dir=out_dir, seed=0))
    sim = SimLoop(collection, retargeter, dataclasses.replace(loop, realtime_priority=rt_priority))
    retarget_ms: list[float] = []
    late_at_start: list[int] = []

    def observe(s: SimLoop) -> None:
        retarget_ms.append(s.last_retarget_ms)
        if s.hand_frames_used == 1 and not late_at_start:  # the client's first frame: measuring starts
            late_at_start.append(s.ticks_late)

    sim.observers.append(observe)
    server = SimServer(sim, ServerConfig(port=0))
    server.start()
    try:
        # The stand-in headset runs in its own process, as a headset would: it must not share our GIL.
        url = f"ws://127.0.0.1:{server.port}/ws?token={server.token}"
        proc = subprocess.run(
            [sys.executable, "-m", "spd_vr._bench", "--client", url, "--seconds", str(seconds + 1.0)]
            + (["--push-task", task, "--push-seed", str(collection.sample.seed)] if push else []),
            capture_output=True,
            text=True,
            timeout=seconds + 120,
        )
        if proc.returncode != 0:
            raise RuntimeError(f"bench client failed: {proc.stderr[-2000:]}")
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        # The last `seconds` of ticks: the client streamed hands throughout them (its start-up is left out).
        n = int(seconds * 60)
        times = sim.tick_times_snapshot_ms()
        warm = times[-n:]
        cpu = sim.tick_times_snapshot_ms(cpu=True)[-n:]
        rt = retarget_ms[-n:]
        worker = sim.retarget_thread
        plan_ms = np.array(list(worker.plan_ms)[-n:] if worker else rt)
        plan_cpu = np.array(list(worker.plan_cpu_ms)[-n:] if worker else [np.nan])
        lat = np.array(result.get("latencies_ms") or [np.nan])
        mesh_bytes = sum(len(m) for m in sim.assets.meshes)
        return {
            "task": task,
            "hands": "push" if push else "synthetic (in the air)",
            "hand_contact_fraction": round(float(result.get("hand_contact_fraction", 0.0)), 3),
            "ticks": len(times),
            "tick_ms_p50": round(float(np.percentile(warm, 50)), 3),
            "tick_ms_p99": round(float(np.percentile(warm, 99)), 3),
            "tick_ms_max": round(float(warm.max()), 3),
            "tick_cpu_ms_p50": round(float(np.percentile(cpu, 50)), 3),
            "tick_cpu_ms_p99": round(float(np.percentile(cpu, 99)), 3),
            "retarget_ms_p50": round(float(np.median(rt)), 3),
            "retarget_thread": worker is not None,
            "retarget_plan_ms_p50": round(float(np.percentile(plan_ms, 50)), 3),
            "retarget_plan_ms_p99": round(float(np.percentile(plan_ms, 99)), 3),
            "retarget_plan_cpu_ms_p99": round(float(np.nanpercentile(plan_cpu, 99)), 3) if worker else None,
            "retarget_late": int(worker.late) if worker else 0,
            "retarget_errors": int(sim.retarget_errors),
            "rows_recorded": int(collection.ticks),
            "ticks_late": int(sim.ticks_late - (late_at_start[0] if late_at_start else 0)),
            "realtime_priority": bool(sim.realtime),
            "pose_frame_bytes": int(np.median(result["frame_bytes"])) if result.get("frame_bytes") else 0,
            "mesh_bytes": int(mesh_bytes),
            "bodies": len(sim.assets.body_ids),
            "latency_ms_p50": round(float(np.nanpercentile(lat, 50)), 2),
            "latency_ms_p99": round(float(np.nanpercentile(lat, 99)), 2),
            "pose_rate_hz": round(result["frames"] / result["seconds"], 1),
            "rejected": dict(server.rejected),
        }
    finally:
        server.stop()


def run(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="spd bench vr", description=__doc__.splitlines()[0])
    parser.add_argument(
        "--scenes",
        nargs="*",
        default=None,
        help="scenes, space- or comma-separated (default: all with tasks)",
    )
    parser.add_argument("--json", action="store_true", help="only the JSON object (implies --quiet)")
    parser.add_argument("--seconds", type=float, default=5.0, help="measured seconds per scene (default 5)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument(
        "--rt-priority",
        type=int,
        default=10,
        help="SCHED_FIFO priority of the sim thread, as `spd collect` uses (default 10; 0: off)",
    )
    parser.add_argument("--client", default=None, help=argparse.SUPPRESS)  # the stand-in headset process
    parser.add_argument("--push-task", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--push-seed", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument(
        "--no-push", action="store_true", help="hands in the air (synthetic operator) instead of pushing"
    )
    parser.add_argument(
        "--baseline",
        action="store_true",
        help="also run each entry with the loop before issue 18 (BASELINE_LOOP), same run",
    )
    args = parser.parse_args(argv or [])
    if args.client:
        result: dict = {}
        _client(args.client, args.seconds, result, args.push_task, args.push_seed)
        return result
    args.quiet = args.quiet or args.json
    scenes = [n for item in args.scenes or [] for n in item.split(",") if n]
    scenes = scenes or [s for s in scene_names() if tasks.list_tasks(s)]
    retargeter = Retargeter()
    out = {
        "machine": {
            "cpus": _cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
        },
        "seconds_per_scene": args.seconds,
        "scenes": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        for scene in scenes:
            for k, task in enumerate(bench_tasks(scene)):
                key = scene if k == 0 else task  # Jenga: "jenga" is the tower, then one entry per layout
                if not args.quiet:
                    print(f"bench vr: {key} ({task}) ...", flush=True)

                def one(loop: SimLoopConfig, name: str, scene: str = scene, task: str = task) -> dict:
                    return bench_scene(
                        scene,
                        args.seconds,
                        retargeter,
                        Path(tmp) / name,
                        args.rt_priority or None,
                        task=task,
                        push=not args.no_push,
                        loop=loop,
                    )

                before = one(BASELINE_LOOP, f"{key}_baseline") if args.baseline else None
                out["scenes"][key] = one(SimLoopConfig(), key)
                if before is not None:
                    out["scenes"][key]["baseline"] = {k: before[k] for k in BASELINE_KEYS}
    p99 = [s["tick_ms_p99"] for s in out["scenes"].values()]
    out["worst_tick_ms_p99"] = max(p99) if p99 else None
    if args.baseline:
        p99 = [s["baseline"]["tick_ms_p99"] for s in out["scenes"].values()]
        out["baseline_worst_tick_ms_p99"] = max(p99) if p99 else None
    out["tick_budget_ms"] = round(1e3 / 60, 2)
    return out


def _cpu_count() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 0


def main(argv: list[str] | None = None) -> int:
    """Console entry point (`spd-vr-bench`): print the JSON object."""
    print(json.dumps(run(sys.argv[1:] if argv is None else argv)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
