"""The teleop process graph, defined once (`build_graph`), and `spd teleop --sim` that runs it on a sim station.

A `Station` picks each node's backend; `sim_station` and `robot_station` are the two there are. Processes
(one per arm, hand, camera and logical component):

    process      kind             sim station                          robot station
    operator     operator_replay  replayed operator stream (`--operator-stream`, or synthetic)    -
    webxr, glove webxr, glove     -                                    wrist poses, hand keypoints
    pedal        pedal            -                                    record / clutch / reset buttons
    leader       leader           operator -> command (stream targets  webxr + glove + pedal clutch ->
                                  or spd-retarget), 60 Hz              spd-retarget -> command, 60 Hz
    {side}_arm   arm              emulated DM motors on a virtual CAN  DM motors on can0 / can1
                                  bus in the process (own thread); both: 120 Hz follower, 250 Hz servo
    {side}_hand  hand             sim Sharpa Wave, 120 Hz              Sharpa SDK
    cam_*        camera           MuJoCo render of the arm + hand      RealSense; both 224x168 JPEG, 30 fps
                                  states
    recorder     recorder         every stream -> <out_dir>/<episode_id>/ (spd.real_episode); sim: from
                                  the start, robot: on the pedal's record button

A `command_source` (`spd_hw._command_source.CommandSource`, e.g. a trained policy) replaces the operator
inputs and the leader: it gets the arm, hand and camera topics and publishes `command` in the leader's place.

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
import sys
import tempfile
import time
from pathlib import Path

from spd_hw._command_source import CommandSource, command_source_spec
from spd_hw._launcher import GraphConfig, Launcher, ProcessSpec
from spd_hw._node_settings import (
    ArmSettings,
    CameraSettings,
    GloveSettings,
    HandSettings,
    LeaderSettings,
    PedalSettings,
    RecorderSettings,
    WebxrSettings,
)
from spd_hw._recorder import preflight_episode_root
from spd_hw._watchdog import WatchdogConfig
from spd_sim import CAMERA_NAMES, joints
from spd_sim.rates import CAMERA_FPS

_log = logging.getLogger(__name__)


SIM_WATCHDOG: dict = {"command_timeout_s": 0.5, "feedback_timeout_s": 0.4}
"""Watchdog bounds of the sim graph: twice/three times the hardware defaults, because the simulated motors
(an emulator thread sharing the arm process) and the leader run on a shared dev box whose scheduler stalls
processes for 100-250 ms at times; a real DM motor answers within the servo period. The fault tests
check the sim graph against these bounds; the in-process tests check the hardware defaults."""


@dataclasses.dataclass
class SimTeleopConfig:
    operator_stream: str | None = None
    """An `operator.h5` (see `spd_hw._operator_replay`); None: a synthetic stream."""
    leader_mode: str = "auto"
    operator_calibration: str | None = None
    """The operator's finger calibration file for the leader's retargeter (`spd calibrate`); None: nominal."""
    cameras: tuple[str, ...] = CAMERA_NAMES
    camera_fps: float = CAMERA_FPS
    """Sim camera rate. 30 fps as on the robot; a software-rendering (no GPU) box may need less."""
    camera_sensor: str | None = None
    """Emulate a real camera's sensor in the sim cameras: "d405" renders the D405's 848x480 frame and takes the
    real capture path (`spd_hw._camera.crop_to_sim`) to 224x168; None renders 224x168 directly."""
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
    """What a graph run left: its run dir, the episodes recorded, every node's stats file and the launcher's
    (monotonic s, process, what) events."""

    run_dir: str
    episodes: list[str]
    stats: dict[str, dict]
    events: list[tuple[float, str, str]]
    stop_reason: str | None

    @classmethod
    def from_launcher(cls, launcher: Launcher) -> TeleopReport:
        stats = read_node_stats(launcher.run_dir)
        episodes = stats.get("recorder", {}).get("episodes", [])
        return cls(str(launcher.run_dir), episodes, stats, launcher.events, launcher.stop_reason)


def operator_calibration_metadata(path: str | None) -> dict[str, str]:
    """What episodes record about the operator's finger calibration: operator, file sha256, format version,
    source and path (spd-retarget's `OperatorCalibration.provenance`), or the nominal map's marker."""
    if path is None:
        return {"operator_calibration": "nominal", "operator_calibration_sha256": "nominal"}
    from spd_retarget import read_operator_calibration

    return {**read_operator_calibration(path).provenance(), "operator_calibration_path": str(path)}


def sim_calibration(operator_calibration: str | None = None) -> dict:
    """The calibration recorded with a sim episode: each arm's motor map (ids, models, directions, zero
    offsets), the motor table, and the hands' calibration (the operator's file, or the nominal map)."""
    from spd_hw._dm_motor import MOTOR_MODELS, YAM_PRO_MOTORS

    return {
        "arms": {side: [dataclasses.asdict(m) for m in YAM_PRO_MOTORS] for side in joints.SIDES},
        "motor_models": {k: dataclasses.asdict(v) for k, v in MOTOR_MODELS.items()},
        "hands": operator_calibration_metadata(operator_calibration),
    }


@dataclasses.dataclass(frozen=True)
class Station:
    """The backends of one station, node by node: what the one graph (`build_graph`) drives.

    `arms`, `hands`, `cameras` hold each node's settings with its backend chosen (emulated motors or CAN, sim
    or vendor hands, sim or RealSense cameras); `build_graph` adds the wiring (who publishes `command`, the
    hand and pedal subscriptions, the sim cameras' pose sources). `inputs` are the operator-input processes
    that feed `leader` (a replayed stream; or WebXR + glove); `pedal` (None: no pedal) is also the arms' reset
    and the recorder's record button, without it the recorder records from the start."""

    arms: dict[str, ArmSettings]
    hands: dict[str, HandSettings]
    cameras: dict[str, CameraSettings]
    inputs: tuple[ProcessSpec, ...]
    leader: LeaderSettings
    pedal: PedalSettings | None
    metadata: dict
    """The episodes' metadata (robot, operator, task, calibration)."""
    record: bool = True
    min_free_bytes: int = 1 << 30
    command_source: CommandSource | None = None
    extra_command_publishers: tuple[str, ...] = ()
    env: dict = dataclasses.field(default_factory=dict)


STATE_TOPICS = tuple(f"{s}_{k}" for s in joints.SIDES for k in ("arm", "hand"))
"""The arm and hand state streams; each is published by the process of the same name."""


def build_graph(station: Station, out_dir: str | os.PathLike, run_dir: str) -> GraphConfig:
    """The teleop process graph, once for every station: inputs -> leader (or a command source) -> arms and
    hands; cameras; recorder. Start order: recorder (2), followers and cameras (1), inputs and leader (0)."""
    pedal = "pedal" if station.pedal is not None else None
    procs = [] if pedal is None else [ProcessSpec("pedal", "pedal", station.pedal, stop_order=0)]
    if station.command_source is None:
        source = "leader"
        procs += [*station.inputs, ProcessSpec("leader", "leader", station.leader, stop_order=0)]
    else:
        source = station.command_source.name
        procs.append(command_source_spec(station.command_source, tuple(station.cameras)))
    leaders = (source, *station.extra_command_publishers)
    for side in joints.SIDES:
        arm = dataclasses.replace(station.arms[side], leader=leaders, pedal=pedal, hand=f"{side}_hand")
        procs.append(ProcessSpec(f"{side}_arm", "arm", arm, on_exit="stop_graph", stop_order=1))
        hand = dataclasses.replace(station.hands[side], leader=leaders)
        procs.append(ProcessSpec(f"{side}_hand", "hand", hand, stop_order=1, nice=2))
    for cam, settings in station.cameras.items():
        if settings.backend == "sim":  # the render shows the robot where the arm and hand processes say
            settings = dataclasses.replace(settings, pose_from={t: t for t in STATE_TOPICS})
        procs.append(ProcessSpec(f"cam_{cam}", "camera", settings, stop_order=1, nice=5))
    if station.record:
        sources = {
            "command": source,
            **{t: t for t in STATE_TOPICS},
            **{f"cam_{c}": f"cam_{c}" for c in station.cameras},
        }
        recorder = RecorderSettings(
            root=str(out_dir),
            sources=sources,
            auto_start=pedal is None,
            pedal=pedal,
            metadata=station.metadata,
            min_free_bytes=station.min_free_bytes,
        )
        procs.append(ProcessSpec("recorder", "recorder", recorder, stop_order=2, nice=1))
    return GraphConfig(run_dir=run_dir, processes=procs, env=dict(station.env))


def sim_station(config: SimTeleopConfig) -> Station:
    """Emulated DM motors on virtual CAN buses inside the arm processes, sim hands, MuJoCo-rendered cameras,
    a replayed (or synthetic) operator stream; no pedal, so the recorder records from the start."""
    watchdog = WatchdogConfig(**config.watchdog)
    return Station(
        arms={
            s: ArmSettings(s, backend="emulated", watchdog=watchdog, sim_control=config.sim_control)
            for s in joints.SIDES
        },
        hands={s: HandSettings(s, backend="sim") for s in joints.SIDES},
        cameras={
            c: CameraSettings(
                c,
                backend="sim",
                fps=config.camera_fps,
                backend_args={} if config.camera_sensor is None else {"sensor": config.camera_sensor},
            )
            for c in config.cameras
        },
        inputs=(ProcessSpec("operator", "operator_replay", {"path": config.operator_stream}, stop_order=0),),
        leader=LeaderSettings(
            mode=config.leader_mode, operator="operator", operator_calibration=config.operator_calibration
        ),
        pedal=None,
        metadata={
            "calibration": sim_calibration(config.operator_calibration),
            "robot": "sim",
            **config.metadata,
        },
        record=config.record,
        min_free_bytes=config.min_free_bytes,
        command_source=config.command_source,
        extra_command_publishers=tuple(config.extra_command_publishers),
        env={
            "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
            "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "LP_NUM_THREADS": "1",  # Mesa llvmpipe (software EGL): one render thread per camera process
        },
    )


def build_sim_graph(config: SimTeleopConfig, out_dir: str | os.PathLike, run_dir: str) -> GraphConfig:
    return build_graph(sim_station(config), out_dir, run_dir)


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
    operator_calibration: str | None = None
    """The operator's finger calibration file for the leader's retargeter (`spd calibrate`); None: nominal."""


def robot_station(config: RobotTeleopConfig) -> Station:
    """DM motors on CAN, vendor hands, RealSense (or OpenCV) cameras, WebXR + glove + pedal into the leader
    (spd-retarget); the recorder starts and stops episodes on the pedal's record button."""
    return Station(
        arms={
            s: ArmSettings(
                s, backend="can", can_interface=config.can_interface, can_channel=config.can_channels[s]
            )
            for s in joints.SIDES
        },
        hands={
            s: HandSettings(s, backend=config.hand_backend, backend_args=config.hand_args.get(s, {}))
            for s in joints.SIDES
        },
        cameras={
            c: CameraSettings(c, backend=config.camera_backend, backend_args=config.camera_args.get(c, {}))
            for c in CAMERA_NAMES
        },
        inputs=(
            ProcessSpec("webxr", "webxr", WebxrSettings(server=config.webxr), stop_order=0),
            ProcessSpec("glove", "glove", GloveSettings(source=config.glove_source), stop_order=0),
        ),
        leader=LeaderSettings(
            mode="retarget",
            webxr="webxr",
            glove="glove",
            pedal="pedal",
            operator_calibration=config.operator_calibration,
        ),
        pedal=PedalSettings(backend=config.pedal_backend, backend_args=config.pedal_args),
        metadata={
            "robot": "yam_pro_sharpa",
            "calibration": {"hands": operator_calibration_metadata(config.operator_calibration)},
            **config.metadata,
        },
        command_source=config.command_source,
        env={"OMP_NUM_THREADS": "1"},
    )


def build_robot_graph(config: RobotTeleopConfig, out_dir: str | os.PathLike, run_dir: str) -> GraphConfig:
    """The hardware graph: `build_graph` on the robot station (`robot_station`)."""
    return build_graph(robot_station(config), out_dir, run_dir)


def read_node_stats(run_dir: str | os.PathLike) -> dict[str, dict]:
    """process name -> its `<run_dir>/<name>.stats.json` (loop stats, rejects, node counters); unreadable
    files are skipped (a node may be replacing its file)."""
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
        preflight_episode_root(out_dir, config.min_free_bytes)  # a clear error before any process starts
    run_dir = config.run_dir or tempfile.mkdtemp(prefix="spd-hw-")
    launcher = Launcher(build_sim_graph(config, out_dir, run_dir))
    launcher.start()
    return launcher


def run_sim_teleop(config: SimTeleopConfig, duration_s: float, out_dir: str | os.PathLike) -> TeleopReport:
    """Run the sim teleop graph for `duration_s` (after start-up), stop it safely, return what happened."""
    launcher = start_sim_teleop(config, out_dir)
    launcher.run(duration_s=duration_s)
    return TeleopReport.from_launcher(launcher)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="spd teleop --sim", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--duration-s", type=float, default=None, help="stop after this long (default: Ctrl-C)"
    )
    parser.add_argument("--out", default="episodes", help="episode root directory")
    parser.add_argument("--operator-stream", default=None, help="operator.h5 to replay (default: synthetic)")
    parser.add_argument("--leader-mode", default="auto", choices=("auto", "retarget", "stream_targets"))
    parser.add_argument("--no-record", action="store_true")
    parser.add_argument(
        "--operator",
        default=None,
        help="operator whose finger calibration the leader loads (`spd calibrate`; 'nominal': the nominal "
        "map); recorded in the episode metadata (default: 'sim', nominal map)",
    )
    parser.add_argument(
        "--operators-dir",
        default=None,
        help="operator calibrations (default $SPD_OPERATORS_DIR or ~/.spd/operators)",
    )
    parser.add_argument("--task", default="sim_teleop", help="task name for the episode metadata")
    parser.add_argument(
        "--camera-sensor",
        default=None,
        choices=("d405",),
        help="emulate the real camera: render its 848x480 frame, then the real capture's crop to 224x168",
    )
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    calibration_path = None
    if args.operator is not None:
        from spd_retarget import CalibrationFileError, load_operator_calibration

        try:
            calibration_path = load_operator_calibration(args.operator, args.operators_dir).path
        except CalibrationFileError as e:
            print(f"spd teleop: error: {e}", file=sys.stderr)
            return 2
    config = SimTeleopConfig(
        operator_stream=args.operator_stream,
        leader_mode=args.leader_mode,
        operator_calibration=None if calibration_path is None else str(calibration_path),
        record=not args.no_record,
        metadata={"operator": args.operator or "sim", "task": args.task},
        camera_sensor=args.camera_sensor,
    )
    launcher = start_sim_teleop(config, args.out)
    t0 = time.monotonic()
    launcher.run(duration_s=args.duration_s)
    rep = TeleopReport.from_launcher(launcher)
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
