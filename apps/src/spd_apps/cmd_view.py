"""`spd view`: the browser (Viser) debugger.

spd view --scene jenga                 a scene at home pose, simulated live
spd view --task jenga_tower_extract --seed 3
spd view retarget                      retargeting from a synthetic hand stream (spd-retarget)
spd view episode runs/demo/episodes/jenga_tower_extract_seed0000.h5
                                       a recorded episode or rollout: timeline scrubber, the three camera
                                       images, contact markers, commands vs measured joints
"""

from __future__ import annotations

import argparse
import sys

WHATS = ("scene", "retarget", "episode")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "what", nargs="?", default="scene", choices=WHATS, help="what to view (default: scene)"
    )
    parser.add_argument("path", nargs="?", default=None, help="episode file (.h5) for `spd view episode`")
    parser.add_argument("--scene", default=None, help="scene name (default: the task's scene, else jenga)")
    parser.add_argument("--task", default=None, help="task name: randomized reset of that task")
    parser.add_argument("--seed", type=int, default=0, help="seed of the randomized reset")
    parser.add_argument("--host", default="127.0.0.1", help="bind address (default localhost only)")
    parser.add_argument("--port", type=int, default=8080)
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds")


def run(args: argparse.Namespace) -> int:
    if args.what == "episode":
        from spd_vr import serve_episode

        if args.path is None:
            raise ValueError("spd view episode needs the episode file: spd view episode PATH")
        serve_episode(
            args.path,
            host=args.host,
            port=args.port,
            duration_s=args.duration,
            announce=lambda url: print(f"spd view: {args.path} at {url} (Ctrl-C to stop)", flush=True),
        )
        return 0
    if args.what == "retarget":
        from spd_retarget import serve_retarget_view

        serve_retarget_view(host=args.host, port=args.port, duration_s=args.duration)
        return 0
    from spd_sim import serve_scene, tasks

    if args.task is not None:
        scene, _sample = tasks.reset_task(args.task, seed=args.seed)
        if args.scene is not None and args.scene != scene.name:
            print(
                f"spd view: task {args.task!r} uses scene {scene.name!r}, not {args.scene!r}", file=sys.stderr
            )
            return 2
    else:
        scene = tasks.build_scene(args.scene or "jenga", seed=args.seed)
    serve_scene(
        scene,
        host=args.host,
        port=args.port,
        duration_s=args.duration,
        announce=lambda url: print(f"spd view: {scene.name} at {url} (Ctrl-C to stop)", flush=True),
    )
    return 0
