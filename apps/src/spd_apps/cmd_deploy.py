"""`spd deploy`: run a trained policy in a closed loop.

    spd deploy runs/demo/policy --task jenga_tower_extract --seed 3          in sim (local engine)
    spd deploy --server ws://127.0.0.1:8000 --task jenga_tower_extract       in sim, policy from `spd serve`
    spd deploy runs/demo/policy --record runs/rollout.h5                     record it (`spd view episode`)
    spd deploy runs/demo/policy --real                                       the robot (spd-hw's graph)
    spd deploy --real --sim --checkpoint runs/demo/policy --duration 10      spd-hw's graph, hardware-in-
                                                                             the-loop sim (emulated motors)

Sim: the task's randomized scene, the three cameras rendered at 224x168, 30 Hz control through spd-policy's
rolling-KV-cache engine, a joint-speed clamp on every command; prints the rubric score.
Real (`--real`): spd-hw's process graph with the policy node (`spd_apps.policy_node`) in the teleop leader's
place: arm/hand states and camera JPEGs in, 56-D commands out at 60 Hz (30 Hz policy steps, interpolated,
speed-clamped), spd-hw's followers and watchdogs as the fail-safe; the recorder writes an spd.real_episode
under --out. `--sim` runs that graph against the hardware-in-the-loop sim.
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
        "--norm-stats", default=None, help="stats.json if the run folder has no norm_stats.json"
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
    check_policy_source(args)
    if args.server is not None:
        from spd_apps.policy_server import RemotePolicy

        return RemotePolicy(args.server, token=args.token)
    from spd_apps.policy_runtime import PolicyRuntime

    return PolicyRuntime.load(args.checkpoint, device=args.device, norm_stats=args.norm_stats)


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


def run(args: argparse.Namespace) -> int:
    from spd_hw import JointSpeedClamp
    from spd_vr.policy_rollout import rollout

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
        f"{'success' if r.success else 'no success'}; speed clamp changed {r.clamped_fraction:.1%} of joint commands; "
        f"{r.wall_s:.1f} s" + (f"; recorded {r.path}" if r.path else "")
    )
    return 0


def run_real(args: argparse.Namespace) -> int:
    import json

    from spd_apps.policy_node import PolicyNodeConfig
    from spd_apps.real_deploy import POLICY_PROCESS, RealDeployConfig, start_real_deploy
    from spd_hw.teleop import report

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
    config = RealDeployConfig(policy, sim=args.sim, camera_fps=args.camera_fps, task=args.task)
    if not args.quiet:
        print(f"spd deploy --real{' --sim' if args.sim else ''}: starting spd-hw's graph", file=sys.stderr)
    launcher = start_real_deploy(config, args.out)
    launcher.run(duration_s=args.duration_s)
    rep = report(launcher)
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
