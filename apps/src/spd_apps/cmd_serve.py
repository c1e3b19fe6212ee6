"""`spd serve CHECKPOINT`: serve a trained policy over a WebSocket (openpi-style msgpack numpy).

    spd serve runs/demo/policy                       ws://127.0.0.1:8000, GET /healthz
    spd serve runs/demo/policy --host 0.0.0.0        LAN: prints a token clients must send
    spd deploy --server ws://127.0.0.1:8000 --task jenga_tower_extract     a client in sim

The protocol (metadata frame on connect, observation in, action chunk out) is in `spd_policy._serving`.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("checkpoint", help="run folder or checkpoint step folder (spd train's --run-dir)")
    parser.add_argument("--host", default="127.0.0.1", help="bind address (default localhost only)")
    parser.add_argument("--port", type=int, default=8000, help="port (default 8000; 0 picks a free one)")
    parser.add_argument("--token", default=None, help="token clients must send (required off localhost)")
    parser.add_argument("--device", default="cpu", help="torch device (default cpu)")
    parser.add_argument(
        "--norm-stats", default=None, help="a dataset's stats.json if the checkpoint carries no statistics"
    )
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds")


def run(args: argparse.Namespace) -> int:
    from spd_apps.policy_node import load_local_policy
    from spd_policy import serve

    runtime = load_local_policy(args.checkpoint, device=args.device, norm_stats=args.norm_stats)
    serve(
        runtime,
        args.host,
        args.port,
        args.token,
        args.duration,
        announce=lambda line: print(f"spd serve: {line}", flush=True),
    )
    return 0
