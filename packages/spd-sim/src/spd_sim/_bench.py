"""`spd bench sim`: physics speed per scene with the robot moving and touching objects, on one core.

For every bench entry (each scene, and each Jenga task layout: tower, loose bricks for the hollow tower and
the tower, criss-cross, the domino row) and every motion of `MOTIONS` (rest, touch, push, crush: scripted
60 Hz command trajectories through `spd_sim._motion`): CPU steps/s, mean contact count, the fraction of
ticks with a hand on an object, and the CPU steps/s and mean Newton iterations of only those ticks; Jenga also on
plain box bricks (the model before the contact pads), and the tower also as issue 18's naive reference
(`issue_reference`: 0.98-size box bricks, MuJoCo's defaults for every option, rest and push). The
wrapper-overhead figures use the touch motion, where both hands come from home onto the
scene's objects and sweep through them. The same commands run twice on the same compiled model from the
same initial state: through `Scene.step` (the wrapper every tool uses) and through a bare `mujoco.mj_step`
loop; the ratio is the wrapper's overhead. Jenga additionally runs with MuJoCo's defaults ("naive") against
SPD's tuned physics options, on the same tower, to show what the tuning buys.

    spd bench sim --json [--seconds 3] [--scenes jenga,mugs] [--repeats 3]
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
from spd_sim import joints
from spd_sim._physics import DEFAULT_PHYSICS, PhysicsOptions
from spd_sim._scene import Scene, SceneConfig
from spd_sim._scenes.registry import scene_names
from spd_sim._tasks import build_scene
from spd_sim.rates import SIM_HZ, SUBSTEPS_PER_CONTROL

NAIVE_PHYSICS = dataclasses.replace(DEFAULT_PHYSICS, sleep=False)
"""MuJoCo's solver defaults with SPD's fixed settings (480 Hz, implicitfast, elliptic, 1 no-slip pass)."""
ISSUE_REFERENCE_PHYSICS = PhysicsOptions(
    timestep_s=0.002,
    integrator=mujoco.mjtIntegrator.mjINT_EULER,
    cone=mujoco.mjtCone.mjCONE_PYRAMIDAL,
    noslip_iterations=0,
    impratio=1.0,
    sleep=False,
)
"""Issue 18's deliberately naive reference: MuJoCo's defaults for everything (500 Hz, Euler, pyramidal cones, no
no-slip, impratio 1, no sleeping), none of SPD's fixed settings; with `ISSUE_REFERENCE_OPTIONS` bricks."""
ISSUE_REFERENCE_OPTIONS = {"brick_contacts": "naive"}
"""Plain box bricks, 0.98 of the nominal width and height (`spd_sim._assets.jenga.BrickContacts.NAIVE`)."""
ISSUE_REFERENCE_MOTIONS = ("rest", "push")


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


POINTING = ("thumb", "middle", "ring", "pinky")
"""Curled digits of a pointing hand (index straight)."""
PUSH_DEPTH_M = 0.035
"""How far the fingertip goes past the pushed object's near side: a Jenga brick comes ~3 cm out."""
PUSH_BELOW_CENTRE_M = 0.002
PUSHER_SIDE = "right"


def push_target(scene: Scene) -> tuple[str, np.ndarray, float]:
    """(body name, unit push direction in the world xy plane, half extent along it [m]) of the object a hand
    pushes: in a Jenga tower the middle brick of layer 8, pushed along its length away from the robot (the
    extraction move); otherwise the free object nearest the objects' centroid, pushed away from the robot."""
    free = [o for o in scene.objects if o.free]
    if not free:
        raise ValueError(f"scene {scene.name!r} has no free object to push")
    names = [o.body for o in free]
    m, d = scene.model, scene.data
    tower_brick = "brick_25"  # layer 8 (0-based), middle brick: mid-height, long axis along the tower x
    if scene.name == "jenga" and len(free) == 54 and tower_brick in names:
        body = tower_brick
        axis = d.xmat[m.body(body).id].reshape(3, 3)[:, 0].copy()
    else:
        pos = d.xpos[[m.body(n).id for n in names]]
        body = names[int(np.argmin(np.linalg.norm(pos - pos.mean(axis=0), axis=1)))]
        axis = np.array([1.0, 0.0, 0.0])
    axis[2] = 0.0
    axis /= np.linalg.norm(axis)
    if axis[0] < 0:
        axis = -axis
    geoms = np.flatnonzero(m.geom_bodyid == m.body(body).id)
    half = _half_extent_along(m, d, geoms, axis)
    return body, axis, half


def _half_extent_along(m: mujoco.MjModel, d: mujoco.MjData, geoms: np.ndarray, axis: np.ndarray) -> float:
    """Half the extent [m] of the geoms' axis-aligned boxes (in their own frames) projected on `axis`."""
    body_pos = d.xpos[m.geom_bodyid[geoms[0]]]
    extent = 0.0
    for g in geoms:
        R = d.geom_xmat[g].reshape(3, 3)
        half = m.geom_aabb[g, 3:]
        centre = d.geom_xpos[g] + R @ m.geom_aabb[g, :3] - body_pos
        extent = max(extent, float(abs(centre @ axis) + np.abs(R.T @ axis) @ half))
    return extent


def push_trajectory(scene: Scene, seconds: float) -> np.ndarray:
    """(n_ticks, 56) commands: the right hand, pointing, brings its index fingertip behind the pushed object
    (`push_target`) at the object's height and pushes it `PUSH_DEPTH_M` past its near side, slowly (the
    last 60% of the ticks); the left arm stays home."""
    body, axis, half = push_target(scene)
    centre = scene.data.xpos[scene.model.body(body).id].copy()
    # 2 mm below the centre line (a finger is about as thick as a brick: aim away from the layer above);
    # low objects: 12 mm above the table, not into it
    centre[2] = max(centre[2] - PUSH_BELOW_CENTRE_M, 0.012)
    near = centre - axis * half
    n_ticks = int(seconds * SIM_HZ / SUBSTEPS_PER_CONTROL)
    q0 = motion.hand_shape_q(_home(), PUSHER_SIDE, POINTING)
    tip = {PUSHER_SIDE: f"{PUSHER_SIDE}_index_fingertip"}
    waypoints = [
        {PUSHER_SIDE: near - 0.06 * axis + np.array([0.0, 0.0, 0.06])},
        {PUSHER_SIDE: near - 0.02 * axis},
        {PUSHER_SIDE: near + PUSH_DEPTH_M * axis},
    ]
    counts = [max(1, int(0.25 * n_ticks)), max(1, int(0.15 * n_ticks)), max(1, int(0.55 * n_ticks))]
    traj = motion.reach_trajectory(scene.model, waypoints, counts, q_start_rad=q0, sites=tip)
    return _fit(traj, n_ticks)


def crush_trajectory(scene: Scene, seconds: float) -> np.ndarray:
    """(n_ticks, 56) commands: both hands come down onto the objects' centre region from above, press 3 cm
    into it and close into fists (squeezing what is under them), then hold."""
    pos = scene.object_positions()
    free = [i for i, o in enumerate(scene.objects) if o.free]
    centre = pos[free].mean(axis=0) if free else np.array([0.42, 0.0, 0.05])
    top = float(pos[free, 2].max()) if free else 0.05
    n_ticks = int(seconds * SIM_HZ / SUBSTEPS_PER_CONTROL)
    z_press = max(0.02, min(top, 0.20) - 0.03)
    waypoints = [
        {"right": centre + [-0.12, -0.05, 0.12], "left": centre + [-0.12, 0.05, 0.12]},
        {
            "right": np.array([centre[0] - 0.08, centre[1] - 0.03, z_press]),
            "left": np.array([centre[0] - 0.08, centre[1] + 0.03, z_press]),
        },
    ]
    counts = [max(1, int(0.3 * n_ticks)), max(1, int(0.3 * n_ticks))]
    traj = motion.reach_trajectory(scene.model, waypoints, counts)
    fist = motion.hand_shape_q(traj[-1], "left", joints.FINGERS)
    fist = motion.hand_shape_q(fist, "right", joints.FINGERS)
    close = [(1 - a) * traj[-1] + a * fist for a in np.linspace(0.0, 1.0, max(1, int(0.2 * n_ticks)))]
    return _fit(np.vstack([traj, close]), n_ticks)


def _home() -> np.ndarray:
    from spd_sim._robot import home_qpos

    return home_qpos()


def _fit(traj: np.ndarray, n_ticks: int) -> np.ndarray:
    """`traj` cut or padded (holding its last command) to `n_ticks` rows."""
    if len(traj) >= n_ticks:
        return traj[:n_ticks]
    return np.vstack([traj, np.repeat(traj[-1:], n_ticks - len(traj), 0)])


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
    """One timed pass of `traj` through `Scene.step` from the initial state, then an untimed pass that
    counts the ticks with a robot-object contact."""
    scene.set_state(scene.initial_state)
    ncon, niter = [], []
    tick_cpu_s = np.empty(len(traj))
    d = scene.data
    t0, c0 = time.perf_counter(), time.thread_time()
    for i, cmd in enumerate(traj):
        c = time.thread_time()
        scene.step(cmd)
        tick_cpu_s[i] = time.thread_time() - c
        ncon.append(d.ncon)
        niter.append(int(d.solver_niter[: max(d.nisland, 1)].max()))
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    # Contact flags measured on a second pass so the bookkeeping is not in the timed loop (the passes
    # agree within sleep-counter noise, see `PhysicsOptions.sleep`).
    scene.set_state(scene.initial_state)
    touching = np.zeros(len(traj), dtype=bool)
    for i, cmd in enumerate(traj):
        scene.step(cmd)
        touching[i] = _robot_object_contact(scene)
    steps = len(traj) * SUBSTEPS_PER_CONTROL
    stable = bool(np.all(np.isfinite(scene.data.qpos)))
    in_contact = tick_cpu_s[touching].sum()
    return {
        "steps_per_s": steps / wall,
        "realtime_factor": steps / wall / SIM_HZ,
        "cpu_steps_per_s": steps / cpu,
        # Only the ticks with a hand on an object (NaN without any): the touched cost, not averaged with a
        # sleeping approach.
        "cpu_steps_per_s_in_contact": (
            int(touching.sum()) * SUBSTEPS_PER_CONTROL / in_contact if in_contact > 0 else float("nan")
        ),
        "mean_solver_iterations_in_contact": (
            float(np.mean(np.array(niter)[touching])) if touching.any() else float("nan")
        ),
        "mean_contacts": float(np.mean(ncon)),
        "hand_object_contact_fraction": float(touching.mean()),
        "stable": stable,
    }


def _median(values: list[float]) -> float | None:
    """Median of the finite values; None (JSON null) where none is finite (no tick in contact)."""
    finite = [v for v in values if np.isfinite(v)]
    return float(np.median(finite)) if finite else None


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
    options: dict | None = None,
) -> dict:
    """Wrapper vs bare loop, alternated `repeats` times; medians. `motion_kind`: one of MOTIONS. `options`:
    the scene's layout options (a task's), default the scene's defaults."""
    scene = build_scene(name, seed=0, options=options, config=SceneConfig(physics=physics))
    traj = trajectory(scene, motion_kind, seconds)
    _run_bare(scene, traj[: len(traj) // 4])  # warm caches
    # Alternate wrapper and bare runs so background load hits both alike; CPU time (time.thread_time) is
    # what the overhead is computed from, since wall time on a shared machine includes other processes.
    wrapper, bare = [], []
    for _ in range(repeats):
        wrapper.append(_run_wrapper(scene, traj))
        bare.append(_run_bare(scene, traj))
    result = {key: _median([w[key] for w in wrapper]) for key in wrapper[0] if key != "stable"}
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


MOTIONS = ("rest", "touch", "push", "crush")
"""rest: arms sway above the untouched objects; touch: both hands descend onto the objects and sweep through
them; push: a pointing index finger pushes one object (a Jenga tower's middle brick of layer 8 along its
length, as in the extraction task); crush: both hands press down into the objects and close into fists."""


def trajectory(scene: Scene, motion_kind: str, seconds: float) -> np.ndarray:
    """The (n_ticks, 56) commands of one of MOTIONS for `scene`."""
    if motion_kind == "rest":
        return rest_trajectory(seconds)
    if motion_kind == "touch":
        return contact_trajectory(scene, seconds)
    if motion_kind == "push":
        return push_trajectory(scene, seconds)
    if motion_kind == "crush":
        return crush_trajectory(scene, seconds)
    from spd_sim._errors import UnknownNameError

    raise UnknownNameError("bench motion", motion_kind, MOTIONS)


def bench_entries() -> dict[str, tuple[str, dict]]:
    """Bench entry -> (scene, layout options): every scene with its default layout, and each distinct Jenga
    task layout under the name of a task that uses it (the tower is the `jenga` entry)."""
    from spd_sim import _task_library  # noqa: F401  (registers the built-in tasks)
    from spd_sim._tasks import get, list_tasks

    entries: dict[str, tuple[str, dict]] = {name: (name, {}) for name in scene_names()}
    seen = [{"layout": "tower"}]
    for task in list_tasks("jenga"):
        options = dict(get(task).options)
        if options not in seen:
            seen.append(options)
            entries[task] = ("jenga", options)
    return entries


REFERENCE_OPTIONS = {"brick_contacts": "box"}
"""Jenga as modelled before the contact pads (plain box bricks): the bench's "before" column."""


def _motion_result(
    name: str,
    seconds: float,
    options: dict,
    kind: str,
    repeats: int,
    physics: PhysicsOptions = DEFAULT_PHYSICS,
) -> dict:
    scene = build_scene(name, seed=0, options=options, config=SceneConfig(physics=physics))
    traj = trajectory(scene, kind, seconds)
    runs = [_run_wrapper(scene, traj) for _ in range(repeats)]
    out = {key: _median([r[key] for r in runs]) for key in runs[0] if key != "stable"}
    out["cpu_realtime_factor"] = out["cpu_steps_per_s"] * physics.timestep_s
    out["stable"] = all(r["stable"] for r in runs)
    return out


def bench_entry(name: str, seconds: float, repeats: int = 3, reference: bool = False) -> dict:
    """Every motion of MOTIONS on one entry of `bench_entries()`; medians of `repeats` runs each. With
    `reference` (Jenga only), the same motions on plain box bricks (`REFERENCE_OPTIONS`) and the speed-up."""
    scene_name, options = bench_entries()[name]
    result: dict = {"scene": scene_name, "options": options, "motions": {}}
    for kind in MOTIONS:
        result["motions"][kind] = _motion_result(scene_name, seconds, options, kind, repeats)
        if reference:
            ref = _motion_result(scene_name, seconds, {**options, **REFERENCE_OPTIONS}, kind, repeats)
            result["motions"][kind]["reference_box_bricks"] = {
                "cpu_steps_per_s": ref["cpu_steps_per_s"],
                "cpu_steps_per_s_in_contact": ref["cpu_steps_per_s_in_contact"],
                "mean_contacts": ref["mean_contacts"],
                "hand_object_contact_fraction": ref["hand_object_contact_fraction"],
                "speedup_cpu": result["motions"][kind]["cpu_steps_per_s"] / ref["cpu_steps_per_s"],
            }
    if reference and options.get("layout", "tower") == "tower":
        # Issue 18's naive reference, same robot and motions: steps are 500 Hz ones there (2 ms).
        result["issue_reference"] = {
            "settings": "brick_contacts=naive (boxes 0.98 x nominal width and height), MuJoCo defaults "
            "(500 Hz, Euler, pyramidal, no no-slip, impratio 1, no sleeping)",
            "motions": {
                kind: _motion_result(
                    scene_name,
                    seconds,
                    {**options, **ISSUE_REFERENCE_OPTIONS},
                    kind,
                    repeats,
                    ISSUE_REFERENCE_PHYSICS,
                )
                for kind in ISSUE_REFERENCE_MOTIONS
            },
        }
    worst = min(result["motions"], key=lambda k: result["motions"][k]["cpu_steps_per_s"])
    result["worst_motion"] = worst
    result["worst_cpu_steps_per_s"] = result["motions"][worst]["cpu_steps_per_s"]
    result["worst_cpu_realtime_factor"] = result["motions"][worst]["cpu_realtime_factor"]
    return result


def run(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(prog="spd bench sim")
    parser.add_argument("--seconds", type=float, default=3.0, help="sim seconds per measurement")
    parser.add_argument(
        "--scenes",
        default=",".join(scene_names()),
        help="comma-separated scene names (jenga: every Jenga task layout) or bench entry names",
    )
    parser.add_argument("--repeats", type=int, default=3, help="runs per measurement (medians)")
    parser.add_argument("--quiet", action="store_true")
    args = parser.parse_args(argv or [])
    pinned = _pin_one_core()
    entries = bench_entries()
    names: list[str] = []
    for item in (n for n in args.scenes.split(",") if n):
        expanded = (
            [e for e, (scene, _) in entries.items() if scene == item] if item in scene_names() else [item]
        )
        for e in expanded:
            if e not in entries:
                from spd_sim._errors import UnknownNameError

                raise UnknownNameError("bench entry", e, entries)
            if e not in names:
                names.append(e)
    result: dict = {
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores_used": 1,
            "affinity": pinned,
            "mujoco": mujoco.__version__,
            "sim_hz": SIM_HZ,
            "timing": "cpu_* figures are process CPU time on the pinned core; others are wall time",
        },
        "motions": MOTIONS,
        "scenes": {},
    }
    for name in names:
        if not args.quiet:
            print(f"[bench sim] {name} ...", file=sys.stderr, flush=True)
        scene_name, options = entries[name]
        entry = bench_entry(name, args.seconds, args.repeats, reference=scene_name == "jenga")
        # The wrapper-overhead figures (wrapper vs bare mj_step) on the touch motion.
        entry.update(bench_scene(scene_name, args.seconds, options=options, repeats=args.repeats))
        result["scenes"][name] = entry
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
