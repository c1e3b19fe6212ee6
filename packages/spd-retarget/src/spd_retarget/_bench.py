"""`spd bench retarget`: per-tick latency of both wrists + both hands, IK variants, and dex-retargeting.

    spd bench retarget --json [--ticks N] [--no-dex] [--dex-python PATH] [--cpu K]

Pinned to one CPU core (`os.sched_setaffinity`, core K, default the first allowed one). All variants run in
this process on the same recorded target streams, so ratios compare like with like:
    * `tick_*`: `Retargeter.tick` with the default config on the synthetic operator (both sides engaged);
      `tick_total_ms` is wall time, `tick_total_cpu_ms` the thread's CPU time (`time.thread_time`), which
      leaves out time the scheduler gave to other processes -- on a shared box the p99 of the first is
      mostly other people's load, the second is the cost of the code.
    * `wrist_ik_variants`: both arms per tick on the wrist-target stream recorded from that run;
      model per_arm/full x QP path lean/mink (plain mink loop) x every installed qpsolvers solver.
    * `hand_ik_variants`: one hand per tick on a reachable stream (fingertips of a smooth random joint
      trajectory) -- accuracy is the max fingertip error after the tick [mm] -- for mink at 1/2/4 iterations
      (lean and plain-mink paths) and mocap at 4/8/16 mj_steps, plus dex-retargeting (position
      retargeting, SLSQP) run by `dex_baseline.py` in the Python given by --dex-python (default
      /tmp/dexvenv/bin/python when it exists), a separate venv so its deps (pinocchio, nlopt, torch)
      never enter this workspace.
Returns one JSON-able dict; quantities are named with units (`_ms`, `_mm`, `_deg`).
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from spd_retarget._diff_ik import installed_qp_solvers
from spd_retarget._hand_ik import HandIK, HandIKConfig
from spd_retarget._hand_model import HandKinematics, fingertip_site_names
from spd_retarget._retargeter import HandInput, Retargeter, RetargeterConfig
from spd_retarget._synthetic_hand import SyntheticOperator
from spd_retarget._wrist_ik import WristIK, WristIKConfig, pose_error
from spd_sim import joints

DEFAULT_DEX_PYTHON = "/tmp/dexvenv/bin/python"


def _stats_ms(samples_s: list[float] | np.ndarray) -> dict[str, float]:
    a = 1e3 * np.asarray(samples_s, dtype=np.float64)
    return {
        "p50": round(float(np.median(a)), 4),
        "p99": round(float(np.percentile(a, 99)), 4),
        "mean": round(float(a.mean()), 4),
        "max": round(float(a.max()), 4),
    }


def _stats(a: list[float] | np.ndarray, digits: int = 3) -> dict[str, float]:
    a = np.asarray(a, dtype=np.float64)
    return {
        "p50": round(float(np.median(a)), digits),
        "p99": round(float(np.percentile(a, 99)), digits),
        "max": round(float(a.max()), digits),
    }


def _log(quiet: bool, *args) -> None:
    if not quiet:
        print(*args, flush=True)


def _operator_inputs(ticks: int) -> list[dict[str, HandInput]]:
    op = SyntheticOperator()
    out = []
    for i in range(ticks):
        s = op.sample(i / 60.0)
        out.append({k: HandInput(v.wrist_position_m, v.wrist_quat_xyzw, v.keypoints_m) for k, v in s.items()})
    return out


def bench_retargeter(ticks: int, warmup: int) -> tuple[dict, list[dict], dict[str, np.ndarray]]:
    """Default Retargeter on the synthetic operator; also returns the wrist targets and fingertip targets seen."""
    rt = Retargeter(RetargeterConfig())
    inputs = _operator_inputs(ticks + warmup)
    total, wrist, hand, tick_wall, tick_cpu = [], [], [], [], []
    wrist_targets, tip_targets = [], {s: [] for s in joints.SIDES}
    for i, inp in enumerate(inputs):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        out = rt.tick(inp, True)
        t1 = time.perf_counter()
        c1 = time.thread_time()
        if i < warmup:
            continue
        tick_wall.append(t1 - t0)
        tick_cpu.append(c1 - c0)
        tm = out.status.timings_ms
        total.append(tm["total_ms"] / 1e3)
        wrist.append(tm["wrist_ik_ms"] / 1e3)
        hand.append(tm["hand_ik_ms"] / 1e3)
        wrist_targets.append(out.status.wrist_targets)
        for s in joints.SIDES:
            tip_targets[s].append(out.status.fingertip_targets_m[s])
    result = {
        "tick_total_ms": _stats_ms(tick_wall),
        "tick_total_cpu_ms": _stats_ms(tick_cpu),
        "wrist_ik_ms": _stats_ms(wrist),
        "hand_ik_ms": _stats_ms(hand),
        "tick_budget_ms": round(1e3 / 60.0, 2),
    }
    return result, wrist_targets, {s: np.array(v) for s, v in tip_targets.items()}


def bench_wrist_variants(targets: list[dict], quiet: bool) -> dict:
    variants: dict[str, WristIKConfig] = {}
    for model in ("per_arm", "full"):
        variants[f"{model}/lean/daqp"] = WristIKConfig(model=model, qp_path="lean")
        for solver in installed_qp_solvers():
            variants[f"{model}/mink/{solver}"] = WristIKConfig(model=model, qp_path="mink", solver=solver)
    out = {}
    for name, cfg in variants.items():
        ik = WristIK(cfg)
        times, cpu, pos_err, rot_err = [], [], [], []
        try:
            for tg in targets:
                c0, t0 = time.thread_time(), time.perf_counter()
                ik.step(tg)
                times.append(time.perf_counter() - t0)
                cpu.append(time.thread_time() - c0)
                for s in joints.SIDES:
                    e_p, e_r = pose_error(*ik.wrist_pose(s), *tg[s])
                    pos_err.append(1e3 * e_p)
                    rot_err.append(np.rad2deg(e_r))
        except Exception as e:  # a solver that fails here is reported, not fatal
            out[name] = {"error": f"{type(e).__name__}: {e}"}
            continue
        out[name] = {
            "both_arms_ms": _stats_ms(times),
            "both_arms_cpu_ms": _stats_ms(cpu),
            "tracking_pos_err_mm": _stats(pos_err),
            "tracking_rot_err_deg": _stats(rot_err),
        }
        _log(quiet, f"wrist {name:24s} cpu p50 {out[name]['both_arms_cpu_ms']['p50']:.3f} ms")
    return out


def reachable_hand_stream(side: str, ticks: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(q (T, 22) [rad], fingertips (T, 5, 3) [m]): a smooth random joint trajectory within limits and its FK."""
    rng = np.random.default_rng(seed)
    lo, hi = joints.JOINT_LIMITS_RAD[joints.hand_slice(side)].T
    mid, amp = 0.5 * (lo + hi), 0.45 * (hi - lo)
    t = np.arange(ticks) / 60.0
    freq = rng.uniform(0.15, 0.6, size=(2, 22))
    phase = rng.uniform(0, 2 * np.pi, size=(2, 22))
    wave = 0.5 * (
        np.sin(2 * np.pi * freq[0] * t[:, None] + phase[0])
        + np.sin(2 * np.pi * freq[1] * t[:, None] + phase[1])
    )
    q = mid + amp * wave
    fk = HandKinematics(side)
    return q, np.array([fk.fingertips_m(qi) for qi in q])


def _hand_run(ik_solve, fk: HandKinematics, targets: np.ndarray, warmup: int) -> dict:
    times, cpu, err = [], [], []
    for i, tg in enumerate(targets):
        c0, t0 = time.thread_time(), time.perf_counter()
        q = ik_solve(tg)
        dt, dc = time.perf_counter() - t0, time.thread_time() - c0
        if i < warmup:
            continue
        times.append(dt)
        cpu.append(dc)
        err.append(1e3 * float(np.linalg.norm(fk.fingertips_m(q) - tg, axis=1).max()))
    return {"per_hand_ms": _stats_ms(times), "per_hand_cpu_ms": _stats_ms(cpu), "tip_err_mm": _stats(err)}


def bench_hand_variants(ticks: int, warmup: int, operator_tips: np.ndarray, quiet: bool) -> dict:
    side = "right"
    _, stream = reachable_hand_stream(side, ticks + warmup)
    fk = HandKinematics(side)
    variants: dict[str, HandIKConfig] = {}
    for it in (1, 2, 4):
        variants[f"mink/lean/iters={it}"] = HandIKConfig(method="mink", iterations=it)
    variants["mink/mink/iters=4"] = HandIKConfig(method="mink", iterations=4, qp_path="mink")
    for steps in (4, 8, 16):
        variants[f"mocap/steps={steps}"] = HandIKConfig(method="mocap", mocap_steps=steps)
    out: dict = {}
    for name, cfg in variants.items():
        ik = HandIK(side, cfg)  # every solver starts from the open hand: the same warm start for all
        res = _hand_run(ik.solve, fk, stream, warmup)
        ik2 = HandIK(side, cfg)
        res["operator_stream_tip_err_mm"] = _hand_run(
            ik2.solve, fk, operator_tips, min(warmup, len(operator_tips) // 2)
        )["tip_err_mm"]
        out[name] = res
        _log(
            quiet,
            f"hand {name:22s} cpu p50 {res['per_hand_cpu_ms']['p50']:.3f} ms  err p50 {res['tip_err_mm']['p50']:.2f} mm",
        )
    return out


def bench_dex(dex_python: str, ticks: int, warmup: int, quiet: bool) -> dict:
    from spd_retarget._urdf_export import hand_urdf

    side = "right"
    _, stream = reachable_hand_stream(side, ticks + warmup)
    fk = HandKinematics(side)
    with tempfile.TemporaryDirectory(prefix="spd-dex-") as tmp:
        urdf = Path(tmp) / f"{side}_sharpa_wave.urdf"
        urdf.write_text(hand_urdf(side))
        targets = Path(tmp) / "targets.npz"
        np.savez(
            targets,
            targets_m=stream,
            link_names=np.array(fingertip_site_names(side)),
            joint_names=np.array([f"{side}_{n}" for n in joints.HAND_JOINTS]),
        )
        out_path = Path(tmp) / "out.npz"
        script = Path(__file__).with_name("_dex_baseline.py")
        cmd = [dex_python, str(script), str(urdf), str(targets), str(out_path)]
        if hasattr(os, "sched_getaffinity"):
            cpu = min(os.sched_getaffinity(0))
            cmd = ["taskset", "-c", str(cpu), *cmd] if _has_taskset() else cmd
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            return {"error": f"dex_baseline failed ({proc.returncode}): {proc.stderr.strip()[-400:]}"}
        data = np.load(out_path)
        q, tick_s, tick_cpu_s = data["q_rad"], data["tick_s"], data["tick_cpu_s"]
    err = [
        1e3 * float(np.linalg.norm(fk.fingertips_m(qi) - tg, axis=1).max())
        for qi, tg in zip(q[warmup:], stream[warmup:], strict=True)
    ]
    res = {
        "per_hand_ms": _stats_ms(tick_s[warmup:]),
        "per_hand_cpu_ms": _stats_ms(tick_cpu_s[warmup:]),
        "tip_err_mm": _stats(err),
    }
    _log(
        quiet,
        f"hand dex-retargeting       cpu p50 {res['per_hand_cpu_ms']['p50']:.3f} ms  err p50 {res['tip_err_mm']['p50']:.2f} mm",
    )
    return res


def _has_taskset() -> bool:
    from shutil import which

    return which("taskset") is not None


def run(argv: list[str]) -> dict:
    parser = argparse.ArgumentParser(prog="spd bench retarget")
    parser.add_argument("--ticks", type=int, default=900)
    parser.add_argument("--warmup", type=int, default=60)
    parser.add_argument("--no-dex", action="store_true")
    parser.add_argument("--dex-python", default=DEFAULT_DEX_PYTHON)
    parser.add_argument("--cpu", type=int, default=None)
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument(
        "--json", action="store_true", help="same as --quiet (`spd bench` may pass it through)"
    )
    args = parser.parse_args(argv)
    quiet = args.quiet or args.json
    cpu = None
    if hasattr(os, "sched_setaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        cpu = args.cpu if args.cpu is not None else allowed[0]
        os.sched_setaffinity(0, {cpu})
    result: dict = {
        "machine": {
            "cpu_pinned": cpu,
            "cpus_on_host": os.cpu_count(),
            "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(),
        },
        "ticks": args.ticks,
    }
    _log(quiet, "retargeter tick ...")
    rt, wrist_targets, tip_targets = bench_retargeter(args.ticks, args.warmup)
    result.update(rt)
    _log(quiet, f"tick total p50 {rt['tick_total_ms']['p50']:.3f} ms p99 {rt['tick_total_ms']['p99']:.3f} ms")
    result["wrist_ik_variants"] = bench_wrist_variants(wrist_targets, quiet)
    hands = bench_hand_variants(args.ticks, args.warmup, tip_targets["right"], quiet)
    default_hand = HandIKConfig()
    default_name = (
        f"mink/lean/iters={default_hand.iterations}"
        if default_hand.method == "mink"
        else f"mocap/steps={default_hand.mocap_steps}"
    )
    result["hand_ik_default"] = default_name
    if not args.no_dex and Path(args.dex_python).exists():
        hands["dex_retargeting"] = bench_dex(args.dex_python, args.ticks, args.warmup, quiet)
    elif not args.no_dex:
        hands["dex_retargeting"] = {"error": f"no dex-retargeting Python at {args.dex_python} (see README)"}
    result["hand_ik_variants"] = hands
    wv = result["wrist_ik_variants"]
    ratios: dict[str, float] = {}
    # Ratios of CPU-time medians (robust to other processes on a shared machine): baseline / default.
    default_wrist = wv.get("per_arm/lean/daqp", {}).get("both_arms_cpu_ms")
    for key, name in (
        ("wrist_plain_mink_over_default_p50", "per_arm/mink/daqp"),
        ("wrist_full_model_lean_over_default_p50", "full/lean/daqp"),
        ("wrist_full_model_plain_mink_over_default_p50", "full/mink/daqp"),
    ):
        other = wv.get(name, {}).get("both_arms_cpu_ms")
        if default_wrist and other:
            ratios[key] = round(other["p50"] / default_wrist["p50"], 2)
    d = hands[default_name]["per_hand_cpu_ms"]["p50"]
    for key, name in (
        ("hand_lean_mink_iters4_over_default_p50", "mink/lean/iters=4"),
        ("hand_plain_mink_iters4_over_default_p50", "mink/mink/iters=4"),
        ("hand_mocap_steps8_over_default_p50", "mocap/steps=8"),
        ("hand_mocap_steps16_over_default_p50", "mocap/steps=16"),
        ("hand_dex_retargeting_over_default_p50", "dex_retargeting"),
    ):
        if "per_hand_cpu_ms" in hands.get(name, {}):
            ratios[key] = round(hands[name]["per_hand_cpu_ms"]["p50"] / d, 2)
    result["ratios"] = ratios
    return result


def main() -> None:
    import json
    import sys

    print(json.dumps(run(sys.argv[1:]), indent=2))


if __name__ == "__main__":
    main()
