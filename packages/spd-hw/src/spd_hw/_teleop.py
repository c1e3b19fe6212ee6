"""`spd teleop --sim`: the whole real-teleop process graph against a simulated robot, recording an episode.

Processes (one per arm, hand, camera and logical component; `build_sim_graph`):

    operator   operator_replay  replayed operator stream (`--operator-stream`, or a synthetic one) -> operator
    leader     leader           operator -> spd-retarget (or the stream's joint targets) -> command, 60 Hz
    left_arm   arm (sim)        DM driver + follower + watchdog, emulated motors on a virtual CAN bus inside
    right_arm  arm (sim)          the process (own thread), 120 Hz follower, 250 Hz servo -> {side}_arm
    left_hand  hand (sim)       command -> sim Sharpa Wave -> {side}_hand, 120 Hz
    right_hand hand (sim)
    cam_*      camera (sim)     arm + hand states -> MuJoCo render 224x168 -> JPEG -> cam_<name>, 30 fps
    recorder   recorder         every stream -> <out_dir>/<episode_id>/ (spd.real_episode)

A `command_source` (`spd_hw._command_source.CommandSource`, e.g. a trained policy) replaces operator + leader:
it gets the arm, hand and camera topics and publishes `command` in the leader's place.

Exit policies: an arm process that dies stops the graph (its motors time out into damping on a real
robot); every other process is restarted (the leader's absence meanwhile trips the arms' watchdogs).

`run_sim_teleop(config, duration_s, out_dir)` runs it and returns a `TeleopReport`; `main(argv)` is the CLI.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import tempfile
import time
from pathlib import Path

from spd_hw._command_source import CommandSource, command_source_spec
from spd_hw._launcher import GraphConfig, Launcher, ProcessSpec
from spd_hw._recorder import preflight
from spd_sim import CAMERA_NAMES, joints
from spd_sim.rates import CAMERA_FPS

_log = logging.getLogger(__name__)


SIM_WATCHDOG: dict = {"command_timeout_s": 0.5, "feedback_timeout_cycles": 75}
"""Watchdog bounds of the sim graph: twice/three times the hardware defaults, because the simulated motors
(an emulator thread sharing the arm process) and the leader run on a shared dev box whose scheduler stalls
processes for 100-250 ms at times; a real DM motor answers within the servo period. The fault tests
check the sim graph against these bounds; the in-process tests check the hardware defaults."""


@dataclasses.dataclass
class SimTeleopConfig:
    operator_stream: str | None = None
    """An `operator.h5` (see `spd_hw._operator_replay`); None: a synthetic stream."""
    leader_mode: str = "auto"
    cameras: tuple[str, ...] = CAMERA_NAMES
    camera_fps: float = CAMERA_FPS
    """Sim camera rate. 30 fps as on the robot; a software-rendering (no GPU) box may need less."""
    record: bool = True
    metadata: dict = dataclasses.field(default_factory=lambda: {"operator": "sim", "task": "sim_teleop"})
    watchdog: dict = dataclasses.field(default_factory=lambda: dict(SIM_WATCHDOG))
    """`spd_hw._watchdog.WatchdogConfig` overrides for both arms (default: `SIM_WATCHDOG`)."""
    sim_control: str | None = None
    """A publisher of `sim_fault` messages the sim arms obey (fault-injection runs)."""
    extra_command_publishers: tuple[str, ...] = ()
    """More publishers of `command` the arms listen to (tests inject malformed messages through one)."""
    run_dir: str | None = None
    """IPC sockets, logs and stats (a short path; default: a new temp dir)."""
    min_free_bytes: int = 256 << 20
    command_source: CommandSource | None = None
    """A process publishing `command` instead of the leader (then no operator replay or leader runs);
    None: the leader."""

    def __post_init__(self) -> None:
        if isinstance(self.command_source, dict):
            self.command_source = CommandSource(**self.command_source)


@dataclasses.dataclass
class TeleopReport:
    run_dir: str
    episodes: list[str]
    stats: dict[str, dict]
    events: list[tuple[float, str, str]]
    stop_reason: str | None


def sim_calibration() -> dict:
    """The calibration recorded with a sim episode: each arm's motor map (ids, models, directions, zero
    offsets), the motor table, and the hands' (nominal) calibration."""
    from spd_hw._dm_motor import MOTOR_MODELS, YAM_PRO_MOTORS

    return {
        "arms": {side: [dataclasses.asdict(m) for m in YAM_PRO_MOTORS] for side in joints.SIDES},
        "motor_models": {k: dataclasses.asdict(v) for k, v in MOTOR_MODELS.items()},
        "hands": {side: "nominal (sim)" for side in joints.SIDES},
    }


def build_sim_graph(config: SimTeleopConfig, out_dir: str | os.PathLike, run_dir: str) -> GraphConfig:
    if config.command_source is None:
        source = "leader"
        procs = [
            ProcessSpec("operator", "operator_replay", {"path": config.operator_stream}, stop_order=0),
            ProcessSpec(
                "leader", "leader", {"operator": "operator", "mode": config.leader_mode}, stop_order=0
            ),
        ]
    else:
        source = config.command_source.name
        procs = [command_source_spec(config.command_source, tuple(config.cameras))]
    leaders = [source, *config.extra_command_publishers]
    for side in joints.SIDES:
        procs.append(
            ProcessSpec(
                f"{side}_arm",
                "arm",
                {
                    "side": side,
                    "sim": True,
                    "leader": leaders,
                    "watchdog": config.watchdog,
                    "sim_control": config.sim_control,
                    "hand": f"{side}_hand",
                },
                on_exit="stop_graph",
                stop_order=1,
            )
        )
        procs.append(
            ProcessSpec(
                f"{side}_hand",
                "hand",
                {"side": side, "backend": "sim", "leader": leaders},
                stop_order=1,
                nice=2,
            )
        )
    for cam in config.cameras:
        procs.append(
            ProcessSpec(
                f"cam_{cam}",
                "camera",
                {
                    "camera": cam,
                    "backend": "sim",
                    "fps": config.camera_fps,
                    **{f"{s}_{k}": f"{s}_{k}" for s in joints.SIDES for k in ("arm", "hand")},
                },
                stop_order=1,
                nice=5,
            )
        )
    if config.record:
        sources = {
            "command": source,
            **{f"{s}_{k}": f"{s}_{k}" for s in joints.SIDES for k in ("arm", "hand")},
        }
        sources.update({f"cam_{c}": f"cam_{c}" for c in config.cameras})
        procs.append(
            ProcessSpec(
                "recorder",
                "recorder",
                {
                    "root": str(out_dir),
                    "sources": sources,
                    "auto_start": True,
                    "metadata": {"calibration": sim_calibration(), "robot": "sim", **config.metadata},
                    "min_free_bytes": config.min_free_bytes,
                },
                stop_order=2,
                nice=1,
            )
        )
    env = {
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "OMP_NUM_THREADS": "1",
        "OPENBLAS_NUM_THREADS": "1",
        "MKL_NUM_THREADS": "1",
        "LP_NUM_THREADS": "1",  # Mesa llvmpipe (software EGL): one render thread per camera process
    }
    return GraphConfig(run_dir=run_dir, processes=procs, env=env)


@dataclasses.dataclass
class RobotTeleopConfig:
    """The real robot's graph: CAN channels per arm, hand IPs, camera serials/devices, input devices."""

    can_channels: dict = dataclasses.field(default_factory=lambda: {"left": "can0", "right": "can1"})
    can_interface: str = "socketcan"
    hand_backend: str = "sharpa_sdk"
    hand_args: dict = dataclasses.field(default_factory=lambda: {"left": {}, "right": {}})
    camera_backend: str = "realsense"
    camera_args: dict = dataclasses.field(default_factory=lambda: {c: {} for c in CAMERA_NAMES})
    """camera -> backend kwargs (`serial` for RealSense, `device` for OpenCV)."""
    glove_source: str = "manus"
    pedal_backend: str = "hid"
    pedal_args: dict = dataclasses.field(default_factory=dict)
    webxr: dict = dataclasses.field(default_factory=dict)
    """`spd_hw._webxr.WebXrConfig` fields (host, port, token)."""
    metadata: dict = dataclasses.field(default_factory=dict)
    command_source: CommandSource | None = None
    """A process publishing `command` instead of the leader (then webxr, glove and leader do not run; the
    pedal still does: reset and record buttons); None: the leader."""


def build_robot_graph(config: RobotTeleopConfig, out_dir: str | os.PathLike, run_dir: str) -> GraphConfig:
    """The hardware graph: webxr + glove + pedal -> leader (spd-retarget) -> DM arms on CAN, vendor hands,
    RealSense cameras; the recorder starts and stops episodes on the pedal's record button."""
    procs = [
        ProcessSpec(
            "pedal",
            "pedal",
            {"backend": config.pedal_backend, "backend_args": config.pedal_args},
            stop_order=0,
        ),
    ]
    if config.command_source is None:
        source = "leader"
        procs += [
            ProcessSpec("webxr", "webxr", {"server": config.webxr}, stop_order=0),
            ProcessSpec("glove", "glove", {"source": config.glove_source}, stop_order=0),
            ProcessSpec(
                "leader",
                "leader",
                {"webxr": "webxr", "glove": "glove", "pedal": "pedal", "mode": "retarget"},
                stop_order=0,
            ),
        ]
    else:
        source = config.command_source.name
        procs.append(command_source_spec(config.command_source, CAMERA_NAMES))
    for side in joints.SIDES:
        procs.append(
            ProcessSpec(
                f"{side}_arm",
                "arm",
                {
                    "side": side,
                    "sim": False,
                    "can_interface": config.can_interface,
                    "can_channel": config.can_channels[side],
                    "leader": source,
                    "pedal": "pedal",
                    "hand": f"{side}_hand",
                },
                on_exit="stop_graph",
                stop_order=1,
            )
        )
        procs.append(
            ProcessSpec(
                f"{side}_hand",
                "hand",
                {
                    "side": side,
                    "backend": config.hand_backend,
                    "backend_args": config.hand_args.get(side, {}),
                    "leader": source,
                },
                stop_order=1,
                nice=2,
            )
        )
    for cam in CAMERA_NAMES:
        procs.append(
            ProcessSpec(
                f"cam_{cam}",
                "camera",
                {
                    "camera": cam,
                    "backend": config.camera_backend,
                    "backend_args": config.camera_args.get(cam, {}),
                },
                stop_order=1,
                nice=5,
            )
        )
    sources = {"command": source, **{f"{s}_{k}": f"{s}_{k}" for s in joints.SIDES for k in ("arm", "hand")}}
    sources.update({f"cam_{c}": f"cam_{c}" for c in CAMERA_NAMES})
    procs.append(
        ProcessSpec(
            "recorder",
            "recorder",
            {
                "root": str(out_dir),
                "sources": sources,
                "pedal": "pedal",
                "auto_start": False,
                "metadata": {"robot": "yam_pro_sharpa", **config.metadata},
            },
            stop_order=2,
            nice=1,
        )
    )
    return GraphConfig(run_dir=run_dir, processes=procs, env={"OMP_NUM_THREADS": "1"})


def read_stats(run_dir: str | os.PathLike) -> dict[str, dict]:
    out = {}
    for p in Path(run_dir).glob("*.stats.json"):
        try:
            out[p.name[: -len(".stats.json")]] = json.loads(p.read_text())
        except (OSError, json.JSONDecodeError):
            continue
    return out


def start_sim_teleop(config: SimTeleopConfig, out_dir: str | os.PathLike) -> Launcher:
    """Build and start the graph (returns the running `Launcher`; supervise with `run()`, end with `stop()`)."""
    if config.record:
        preflight(out_dir, config.min_free_bytes)  # a clear error before any process starts
    run_dir = config.run_dir or tempfile.mkdtemp(prefix="spd-hw-")
    launcher = Launcher(build_sim_graph(config, out_dir, run_dir))
    launcher.start()
    return launcher


def run_sim_teleop(config: SimTeleopConfig, duration_s: float, out_dir: str | os.PathLike) -> TeleopReport:
    """Run the sim teleop graph for `duration_s` (after start-up), stop it safely, return what happened."""
    launcher = start_sim_teleop(config, out_dir)
    launcher.run(duration_s=duration_s)
    return report(launcher)


def report(launcher: Launcher) -> TeleopReport:
    stats = read_stats(launcher.run_dir)
    episodes = stats.get("recorder", {}).get("episodes", [])
    return TeleopReport(str(launcher.run_dir), episodes, stats, launcher.events, launcher.stop_reason)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="spd teleop --sim", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--duration-s", type=float, default=None, help="stop after this long (default: Ctrl-C)"
    )
    parser.add_argument("--out", default="episodes", help="episode root directory")
    parser.add_argument("--operator-stream", default=None, help="operator.h5 to replay (default: synthetic)")
    parser.add_argument("--leader-mode", default="auto", choices=("auto", "retarget", "stream_targets"))
    parser.add_argument("--no-record", action="store_true")
    parser.add_argument("--operator", default="sim", help="operator name for the episode metadata")
    parser.add_argument("--task", default="sim_teleop", help="task name for the episode metadata")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    config = SimTeleopConfig(
        operator_stream=args.operator_stream,
        leader_mode=args.leader_mode,
        record=not args.no_record,
        metadata={"operator": args.operator, "task": args.task},
    )
    launcher = start_sim_teleop(config, args.out)
    t0 = time.monotonic()
    launcher.run(duration_s=args.duration_s)
    rep = report(launcher)
    print(
        json.dumps(
            {
                "episodes": rep.episodes,
                "run_dir": rep.run_dir,
                "stop_reason": rep.stop_reason,
                "seconds": round(time.monotonic() - t0, 1),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
