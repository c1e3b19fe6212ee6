"""`spd deploy`: run a trained policy in a closed loop.

    spd deploy runs/demo/policy --task jenga_tower_extract --seed 3          in sim (local engine)
    spd deploy --server ws://127.0.0.1:8000 --task jenga_tower_extract       in sim, policy from `spd serve`
    spd deploy runs/demo/policy --record runs/rollout.h5                     record it (`spd view episode`)
    spd deploy runs/demo/policy --real --pedal-hid 05f3:00ff                 the robot (spd-hw's graph)
    spd deploy runs/demo/policy --real --left-can can2 --right-can can3 --left-hand-ip 10.0.0.11 \
        --right-hand-ip 10.0.0.12 --camera top=123456789012 --pedal-hid 05f3:00ff      station hardware
    spd deploy --real --sim --checkpoint runs/demo/policy --duration 10      spd-hw's graph, hardware-in-
                                                                             the-loop sim (emulated motors)

Sim: the task's randomized scene, the three cameras rendered at 224x168, 30 Hz control through spd-policy's
rolling-KV-cache engine, a joint-speed clamp on every command; prints the rubric score.
Real (`--real`): spd-hw's process graph with the policy node (`spd_apps.policy_node`) in the teleop leader's
place: arm/hand states and camera JPEGs in, 56-D commands out at 60 Hz (30 Hz policy steps, interpolated,
speed-clamped), spd-hw's followers and watchdogs as the fail-safe; the recorder writes an spd.real_episode
under --out (recording starts on the pedal's record button). `--sim` runs that graph against the
hardware-in-the-loop sim; without `--sim` the station flags (CAN channels, hand addresses, camera serials,
pedal) fill spd-hw's `RobotTeleopConfig`, whose defaults they show.
"""

from __future__ import annotations

import argparse
import sys


def add_policy_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", nargs="?", default=None, help="run folder or checkpoint step folder")
    parser.add_argument(
        "--checkpoint", dest="checkpoint_opt", default=None, metavar="CKPT", help="same as the positional"
    )
    parser.add_argument(
        "--server", default=None, help="ws://HOST:PORT of `spd serve` instead of a checkpoint"
    )
    parser.add_argument("--token", default=None, help="token of a server bound off localhost")
    parser.add_argument("--device", default="cpu", help="torch device of the local engine (default cpu)")
    parser.add_argument(
        "--norm-stats", default=None, help="a dataset's stats.json if the checkpoint carries no statistics"
    )


def check_policy_source(args: argparse.Namespace) -> None:
    """Merge `--checkpoint` into the positional checkpoint; exactly one of checkpoint and --server."""
    if getattr(args, "checkpoint_opt", None) is not None:
        if args.checkpoint is not None and args.checkpoint != args.checkpoint_opt:
            raise ValueError("give the checkpoint once (positional or --checkpoint)")
        args.checkpoint = args.checkpoint_opt
    if (args.checkpoint is None) == (args.server is None):
        raise ValueError("give a checkpoint or --server ws://HOST:PORT (one of them)")


def make_policy(args: argparse.Namespace):
    from spd_apps.policy_node import open_policy

    check_policy_source(args)
    return open_policy(
        args.checkpoint, args.server, token=args.token, device=args.device, norm_stats=args.norm_stats
    )


STATION_FLAGS = {
    "can_interface": "--can-interface",
    "left_can": "--left-can",
    "right_can": "--right-can",
    "left_hand_ip": "--left-hand-ip",
    "right_hand_ip": "--right-hand-ip",
    "camera_backend": "--camera-backend",
    "camera": "--camera",
    "pedal_backend": "--pedal-backend",
    "pedal_hid": "--pedal-hid",
}
"""Flags of the station's hardware (`--real` without `--sim`), by argparse dest."""
CAMERA_ID_KEYS = {"realsense": "serial", "opencv": "device"}
"""Camera backend of the station -> the backend argument a `--camera NAME=ID` fills."""
PEDAL_BACKENDS = ("hid", "keyboard")


def add_station_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group(
        "station hardware (--real without --sim; defaults of spd_hw._teleop.RobotTeleopConfig)"
    )
    g.add_argument(
        "--can-interface", default=None, help="python-can interface of the arms (default socketcan)"
    )
    for side, channel in (("left", "can0"), ("right", "can1")):
        g.add_argument(
            f"--{side}-can",
            default=None,
            metavar="CHANNEL",
            help=f"{side} arm's CAN channel (default {channel})",
        )
    for side in ("left", "right"):
        g.add_argument(
            f"--{side}-hand-ip",
            default=None,
            metavar="IP",
            help=f"{side} Sharpa Wave hand's address (default: the SDK backend's, 192.168.1.10)",
        )
    g.add_argument(
        "--camera-backend",
        choices=tuple(CAMERA_ID_KEYS),
        default=None,
        help="station cameras (default realsense)",
    )
    g.add_argument(
        "--camera",
        action="append",
        default=None,
        metavar="NAME=ID",
        help="camera NAME (top, left_wrist, right_wrist) by RealSense serial, or with --camera-backend opencv "
        "by device index or path; once per camera (default: any connected RealSense)",
    )
    g.add_argument("--pedal-backend", choices=PEDAL_BACKENDS, default=None, help="foot pedal (default hid)")
    g.add_argument(
        "--pedal-hid",
        default=None,
        metavar="VID:PID",
        help="USB vendor:product id (hex) of the HID foot pedal; needed with the hid pedal",
    )


def _hex_id(text: str, what: str) -> int:
    try:
        return int(text, 16)
    except ValueError:
        raise ValueError(f"--pedal-hid: {what} {text!r} is not a hex number (e.g. 05f3:00ff)") from None


def robot_config(args: argparse.Namespace):
    """The station flags -> `spd_hw._teleop.RobotTeleopConfig` (unset flags keep its defaults)."""
    from spd_hw import RobotTeleopConfig
    from spd_sim import CAMERA_NAMES

    base = RobotTeleopConfig()
    can_channels = dict(base.can_channels)
    hand_args = {side: dict(a) for side, a in base.hand_args.items()}
    for side in ("left", "right"):
        if getattr(args, f"{side}_can") is not None:
            can_channels[side] = getattr(args, f"{side}_can")
        if getattr(args, f"{side}_hand_ip") is not None:
            hand_args.setdefault(side, {})["ip"] = getattr(args, f"{side}_hand_ip")
    camera_backend = args.camera_backend or base.camera_backend
    if camera_backend not in CAMERA_ID_KEYS:
        raise ValueError(f"camera backend {camera_backend!r}: the station's are {sorted(CAMERA_ID_KEYS)}")
    camera_args = {name: dict(base.camera_args.get(name, {})) for name in CAMERA_NAMES}
    for item in args.camera or []:
        name, sep, ident = item.partition("=")
        if not sep or not ident:
            raise ValueError(f"--camera expects NAME=ID, got {item!r}")
        if name not in CAMERA_NAMES:
            raise ValueError(
                f"--camera {item!r}: unknown camera {name!r}; cameras: {', '.join(CAMERA_NAMES)}"
            )
        key = CAMERA_ID_KEYS[camera_backend]
        if key in camera_args[name]:
            raise ValueError(f"--camera: camera {name!r} given twice")
        camera_args[name][key] = int(ident) if key == "device" and ident.isdigit() else ident
    pedal_backend = args.pedal_backend or base.pedal_backend
    pedal_args = dict(base.pedal_args)
    if args.pedal_hid is not None:
        if pedal_backend != "hid":
            raise ValueError(f"--pedal-hid is for the hid pedal, not --pedal-backend {pedal_backend}")
        vid, sep, pid = args.pedal_hid.partition(":")
        if not sep:
            raise ValueError(f"--pedal-hid expects VID:PID in hex (e.g. 05f3:00ff), got {args.pedal_hid!r}")
        pedal_args.update(vendor_id=_hex_id(vid, "vendor id"), product_id=_hex_id(pid, "product id"))
    if pedal_backend == "hid" and "vendor_id" not in pedal_args:
        raise ValueError(
            "the hid foot pedal needs its USB id: give --pedal-hid VID:PID (hex, `lsusb` shows it), "
            "or --pedal-backend keyboard"
        )
    return RobotTeleopConfig(
        can_channels=can_channels,
        can_interface=args.can_interface or base.can_interface,
        hand_args=hand_args,
        camera_backend=camera_backend,
        camera_args=camera_args,
        pedal_backend=pedal_backend,
        pedal_args=pedal_args,
    )


def real_deploy_config(args: argparse.Namespace):
    """`spd deploy --real [--sim]`'s flags -> `spd_apps.real_deploy.RealDeployConfig`."""
    from spd_apps.policy_node import PolicyNodeConfig
    from spd_apps.real_deploy import RealDeployConfig

    check_policy_source(args)
    policy = PolicyNodeConfig(
        checkpoint=None if args.checkpoint is None else str(args.checkpoint),
        server=args.server,
        token=args.token,
        device=args.device,
        norm_stats=args.norm_stats,
        arm_speed_rad_s=args.arm_speed,
        hand_speed_rad_s=args.hand_speed,
    )
    station = [flag for dest, flag in STATION_FLAGS.items() if getattr(args, dest, None) is not None]
    if args.sim:
        if station:
            raise ValueError(f"{', '.join(station)}: station hardware flags are for --real without --sim")
        return RealDeployConfig(policy, sim=True, camera_fps=args.camera_fps, task=args.task)
    if args.camera_fps is not None:
        raise ValueError("--camera-fps is the sim cameras' rate (--real --sim); the station's run at 30 fps")
    return RealDeployConfig(policy, sim=False, task=args.task, robot=robot_config(args))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_policy_arguments(parser)
    parser.add_argument("--task", default="jenga_tower_extract", help="task (default jenga_tower_extract)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the randomized reset (default 0)")
    parser.add_argument(
        "--duration-s", "--duration", type=float, default=8.0, help="trial length [s] (default 8)"
    )
    parser.add_argument("--arm-speed", type=float, default=2.0, help="arm joint-speed clamp [rad/s]")
    parser.add_argument("--hand-speed", type=float, default=6.0, help="hand joint-speed clamp [rad/s]")
    parser.add_argument(
        "--record", default=None, metavar="PATH", help="record the rollout as a sim episode (.h5)"
    )
    parser.add_argument("--real", action="store_true", help="run on the robot through spd-hw's process graph")
    parser.add_argument(
        "--sim", action="store_true", help="with --real: spd-hw's hardware-in-the-loop sim graph"
    )
    parser.add_argument(
        "--out", default="episodes", help="with --real: episode root of the recorder (default episodes)"
    )
    parser.add_argument(
        "--camera-fps", type=float, default=None, help="with --real --sim: sim camera rate (default 30)"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress")
    add_station_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from spd_hw import JointSpeedClamp
    from spd_vr import rollout

    if args.real:
        return run_real(args)
    if args.sim:
        raise ValueError("--sim selects the hardware-in-the-loop graph of --real; give --real --sim")
    policy = make_policy(args)

    def progress(k: int, n: int) -> None:
        if not args.quiet and (k % 30 == 0 or k == n):
            print(f"\rspd deploy: step {k}/{n}", end="", file=sys.stderr, flush=True)

    r = rollout(
        policy,
        args.task,
        args.seed,
        duration_s=args.duration_s,
        clamp=JointSpeedClamp(args.arm_speed, args.hand_speed),
        record_path=args.record,
        on_step=progress,
    )
    if not args.quiet:
        print(file=sys.stderr)
    print(
        f"spd deploy: {r.task} seed {r.seed}: score {r.score}/{r.max_score} (best {r.stages_reached}), "
        f"{'success' if r.reached_success else 'no success'}; speed clamp changed {r.clamped_fraction:.1%} of joint commands; "
        f"{r.wall_s:.1f} s" + (f"; recorded {r.path}" if r.path else "")
    )
    return 0


def run_real(args: argparse.Namespace) -> int:
    import json

    from spd_apps.real_deploy import POLICY_PROCESS, start_real_deploy
    from spd_hw import TeleopReport

    config = real_deploy_config(args)
    if not args.quiet:
        print(f"spd deploy --real{' --sim' if args.sim else ''}: starting spd-hw's graph", file=sys.stderr)
    launcher = start_real_deploy(config, args.out)
    launcher.run(duration_s=args.duration_s)
    rep = TeleopReport.from_launcher(launcher)
    node = rep.stats.get(POLICY_PROCESS, {})
    arms = {s: rep.stats.get(f"{s}_arm", {}).get("safety") for s in ("left", "right")}
    print(
        json.dumps(
            {
                "episodes": rep.episodes,
                "run_dir": rep.run_dir,
                "stop_reason": rep.stop_reason,
                "commands": node.get("commands", 0),
                "policy_steps": node.get("policy_steps", 0),
                "clamped_fraction": round(node.get("clamped_fraction", 0.0), 4),
                "arm_safety": arms,
            }
        )
    )
    return 0
