"""`spd bench sim`: physics speed per scene with the robot moving and touching objects, on one core.

For every scene: a scripted 60 Hz command trajectory (`spd_sim._motion`) brings both hands from home onto the
scene's objects and sweeps through them. The same commands run twice on the same compiled model from the
same initial state: through `Scene.step` (the wrapper every tool uses) and through a bare `mujoco.mj_step`
loop; the ratio is the wrapper's overhead. Jenga additionally runs with MuJoCo's defaults ("naive") against
SPD's tuned physics options, on the same tower, to show what the tuning buys.

    spd bench sim --json [--seconds 3] [--scenes jenga,mugs]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time

import mujoco
import numpy as np

from spd_sim import _motion as motion
from spd_sim._physics import DEFAULT_PHYSICS, PhysicsOptions
from spd_sim._scene import Scene, SceneConfig
from spd_sim._scenes.registry import scene_names
from spd_sim._tasks import build_scene
from spd_sim.rates import SIM_HZ, SUBSTEPS_PER_CONTROL

NAIVE_PHYSICS = dataclasses.replace(DEFAULT_PHYSICS, sleep=False)
"""MuJoCo's solver defaults with SPD's fixed settings (480 Hz, implicitfast, elliptic, 1 no-slip pass)."""


def _pin_one_core() -> str:
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        return "pinned to 1 core"
    except (AttributeError, OSError):  # pragma: no cover - non-Linux
        return "not pinned"


def contact_trajectory(scene: Scene, seconds: float) -> np.ndarray:
    """(n_ticks, 56) commands: both hands descend onto the objects' centroid region and sweep through it."""
    pos = scene.object_positions()
    free = [i for i, o in enumerate(scene.objects) if o.free]
    if free:
        # The free object nearest the objects' centroid (the centroid itself can be empty space, e.g.
        # between two plates).
        centroid = pos[free].mean(axis=0)
        centre = pos[free][np.argmin(np.linalg.norm(pos[free] - centroid, axis=1))]
    else:
        centre = np.array([0.42, 0.0, 0.05])
    top = float(pos[free, 2].max()) if free else 0.05
    n_ticks = int(seconds * SIM_HZ / SUBSTEPS_PER_CONTROL)
    z_touch = max(0.06, min(top, 0.20))
    waypoints = [
        {"right": centre + [-0.16, -0.10, 0.15], "left": centre + [-0.16, 0.10, 0.15]},
        {
            "right": np.array([centre[0] - 0.12, centre[1] - 0.06, z_touch + 0.02]),
            "left": np.array([centre[0] - 0.12, centre[1] + 0.06, z_touch + 0.02]),
        },
        {
            "right": np.array([centre[0] - 0.05, centre[1] - 0.02, z_touch]),
            "left": np.array([centre[0] - 0.05, centre[1] + 0.02, z_touch]),
        },
        {
            "right": np.array([centre[0] - 0.02, centre[1] + 0.04, z_touch]),
            "left": np.array([centre[0] - 0.02, centre[1] - 0.04, z_touch]),
        },
    ]
    traj = motion.reach_trajectory(scene.model, waypoints, max(2, n_ticks // len(waypoints)))
    return (
        traj[:n_ticks]
        if len(traj) >= n_ticks
        else np.vstack([traj, np.repeat(traj[-1:], n_ticks - len(traj), 0)])
    )


def rest_trajectory(seconds: float) -> np.ndarray:
    """(n_ticks, 56) commands: both arms sway +-0.15 rad in yaw above the table, touching nothing."""
    from spd_sim._robot import home_qpos

    n_ticks = int(seconds * SIM_HZ / SUBSTEPS_PER_CONTROL)
    sway = np.zeros(56)
    sway[[0, 28]] = 0.15
    return np.array([home_qpos() + np.sin(2 * np.pi * t / 240) * sway for t in range(n_ticks)])


def _robot_object_contact(scene: Scene) -> bool:
    d, m = scene.data, scene.model
    if d.ncon == 0:
        return False
    geoms = np.array([[c.geom1, c.geom2] for c in d.contact[: d.ncon]])
    bodies = m.geom_bodyid[geoms]
    robot = np.isin(m.body_rootid[bodies], scene.robot_root_ids)
    obj = np.isin(bodies, scene.object_body_ids)
    return bool(np.any((robot[:, 0] & obj[:, 1]) | (robot[:, 1] & obj[:, 0])))


def _run_wrapper(scene: Scene, traj: np.ndarray) -> dict:
    scene.set_state(scene.initial_state)
    ncon, touching = [], 0
    t0, c0 = time.perf_counter(), time.thread_time()
    for cmd in traj:
        scene.step(cmd)
        ncon.append(scene.data.ncon)
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    # Contact fraction measured on a second pass so the bookkeeping is not in the timed loop.
    scene.set_state(scene.initial_state)
    for cmd in traj:
        scene.step(cmd)
        touching += _robot_object_contact(scene)
    steps = len(traj) * SUBSTEPS_PER_CONTROL
    stable = bool(np.all(np.isfinite(scene.data.qpos)))
    return {
        "steps_per_s": steps / wall,
        "realtime_factor": steps / wall / SIM_HZ,
        "cpu_steps_per_s": steps / cpu,
        "mean_contacts": float(np.mean(ncon)),
        "hand_object_contact_fraction": touching / len(traj),
        "stable": stable,
    }


def _run_bare(scene: Scene, traj: np.ndarray) -> tuple[float, float]:
    """(wall, cpu) steps/s of a bare mj_step loop over the same commands from the same state."""
    m = scene.model
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, scene.initial_state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(m, d)
    t0, c0 = time.perf_counter(), time.thread_time()
    for cmd in traj:
        d.ctrl[:56] = cmd
        mujoco.mj_step(m, d, nstep=SUBSTEPS_PER_CONTROL)
    steps = len(traj) * SUBSTEPS_PER_CONTROL
    return steps / (time.perf_counter() - t0), steps / (time.thread_time() - c0)


def bench_scene(
    name: str,
    seconds: float,
    physics: PhysicsOptions = DEFAULT_PHYSICS,
    motion_kind: str = "touch",
    repeats: int = 3,
) -> dict:
    """Wrapper vs bare loop, alternated `repeats` times; medians. `motion_kind`: "touch" (hands onto the
    objects) or "rest" (arms sway above an untouched scene)."""
    scene = build_scene(name, seed=0, config=SceneConfig(physics=physics))
    traj = contact_trajectory(scene, seconds) if motion_kind == "touch" else rest_trajectory(seconds)
    _run_bare(scene, traj[: len(traj) // 4])  # warm caches
    # Alternate wrapper and bare runs so background load hits both alike; CPU time (time.thread_time) is
    # what the overhead is computed from, since wall time on a shared machine includes other processes.
    wrapper, bare = [], []
    for _ in range(repeats):
        wrapper.append(_run_wrapper(scene, traj))
        bare.append(_run_bare(scene, traj))
    result = {key: float(np.median([w[key] for w in wrapper])) for key in wrapper[0] if key != "stable"}
    result["stable"] = all(w["stable"] for w in wrapper)
    bare_wall = float(np.median([b[0] for b in bare]))
    bare_cpu = float(np.median([b[1] for b in bare]))
    result["bare_mj_step_steps_per_s"] = bare_wall
    result["bare_mj_step_cpu_steps_per_s"] = bare_cpu
    result["bare_realtime_factor"] = bare_wall / SIM_HZ
    result["wrapper_overhead_pct"] = 100.0 * (bare_cpu / result["cpu_steps_per_s"] - 1.0)
    result["sim_seconds"] = seconds
    result["motion"] = motion_kind
    return result


def run(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="spd bench sim")
    parser.add_argument("--seconds", type=float, default=3.0, help="sim seconds per measurement")
    parser.add_argument("--scenes", default=",".join(scene_names()), help="comma-separated scene names")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv or [])
    pinned = _pin_one_core()
    names = [n for n in args.scenes.split(",") if n]
    result: dict = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores_used": 1,
            "affinity": pinned,
            "mujoco": mujoco.__version__,
            "sim_hz": SIM_HZ,
        },
        "scenes": {},
    }
    for name in names:
        if not args.quiet:
            print(f"[bench sim] {name} ...", file=sys.stderr, flush=True)
        result["scenes"][name] = bench_scene(name, args.seconds)
    if "jenga" in names:
        if not args.quiet:
            print("[bench sim] jenga naive vs tuned ...", file=sys.stderr, flush=True)
        tuning: dict = {}
        for kind in ("rest", "touch"):
            naive = bench_scene("jenga", args.seconds, NAIVE_PHYSICS, kind, repeats=1)
            if kind == "touch":
                tuned = result["scenes"]["jenga"]
            else:
                tuned = bench_scene("jenga", args.seconds, DEFAULT_PHYSICS, kind, repeats=1)
            tuning[kind] = {
                "naive_cpu_steps_per_s": naive["cpu_steps_per_s"],
                "naive_realtime_factor": naive["realtime_factor"],
                "tuned_cpu_steps_per_s": tuned["cpu_steps_per_s"],
                "tuned_realtime_factor": tuned["realtime_factor"],
                "speedup_cpu": tuned["cpu_steps_per_s"] / naive["cpu_steps_per_s"],
                "hand_object_contact_fraction": tuned["hand_object_contact_fraction"],
            }
        tuning["naive_settings"] = "PhysicsOptions(sleep=False): MuJoCo's solver defaults"
        tuning["tuned_settings"] = {
            f.name: str(getattr(DEFAULT_PHYSICS, f.name)) for f in dataclasses.fields(DEFAULT_PHYSICS)
        }
        result["jenga_tuning"] = tuning
    return result


def main() -> None:  # `spd-sim-bench`
    import json

    print(json.dumps(run(sys.argv[1:])))


if __name__ == "__main__":
    main()
