"""`spd render DATASET`: render the three cameras (224x168 RGB + instance masks) of a training dataset.

    spd render runs/demo/dataset                 CPU OpenGL renderer (MUJOCO_GL=egl for headless)
    spd render runs/demo/dataset --backend warp  MuJoCo Warp batch renderer (GPU)
    spd render DS --backend warp --devices cuda:0,cuda:1   episodes sharded over GPUs, one process each

Resumes where a stopped render left off (spd-data's `render_dataset`, scenes rebuilt from the task registry).
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", help="training dataset folder (made by `spd data build`)")
    parser.add_argument("--backend", choices=("cpu", "warp"), default="cpu", help="renderer (default cpu)")
    parser.add_argument("--nworld", type=int, default=64, help="states per Warp batch (default 64)")
    parser.add_argument("--device", default=None, help="Warp device (default: Warp's default)")
    parser.add_argument(
        "--devices",
        default=None,
        help="comma-separated devices to shard the episodes over, one process each (e.g. cuda:0,cuda:1)",
    )
    parser.add_argument("--max-frames", type=int, default=None, help="stop after this many image steps")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from spd_data import render_dataset, render_dataset_sharded

    if args.devices:
        if args.device or args.max_frames is not None:
            raise ValueError("--devices takes neither --device nor --max-frames")
        devices = [d.strip() for d in args.devices.split(",") if d.strip()]
        n = render_dataset_sharded(args.dataset, devices, backend=args.backend, nworld=args.nworld)
        print(f"spd render: {n} image steps rendered in {args.dataset} on {', '.join(devices)}")
        return 0
    n = render_dataset(
        args.dataset,
        backend=args.backend,
        nworld=args.nworld,
        device=args.device,
        progress=not args.quiet,
        max_frames=args.max_frames,
    )
    print(f"spd render: {n} image steps rendered in {args.dataset}")
    return 0
