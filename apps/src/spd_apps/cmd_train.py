"""`spd train`: pre-train a policy with spd-policy's trainer on a training dataset (or the synthetic task).

    spd train --dataset runs/demo/dataset --small --steps 200 --run-dir runs/small
    spd train --synthetic --tiny --steps 200 --run-dir runs/tiny        CPU smoke run, no data
    spd train --dataset DATA --run-dir runs/pre                          the published 222M configuration

Every spd-policy training flag applies (below); `--dataset` feeds spd-data's window loader (windows of the
model's `seq_steps`), and the dataset's normalisation statistics are copied into the run folder
(`norm_stats.json`) so that `spd deploy`, `spd eval` and `spd serve` normalise exactly as training did.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

NORM_STATS_JSON = "norm_stats.json"


def build_parser(prog: str, description: str) -> argparse.ArgumentParser:
    from spd_policy.train import build_parser as policy_parser

    p = policy_parser(prog)
    p.description = description + "\n" + (__doc__ or "")
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument(
        "--dataset", default=None, help="training dataset folder (`spd data build` + `spd render`)"
    )
    p.add_argument(
        "--small", action="store_true", help="small CPU model at the real 168x224 resolution (spd demo's)"
    )
    p.add_argument("--workers", type=int, default=0, help="loader worker processes (default 0)")
    return p


def training_config(args: argparse.Namespace):
    from spd_apps.policy_data import small_policy_config
    from spd_policy.train import config_from_args

    cfg = config_from_args(args)
    if args.small:
        overrides = {}
        if args.window is not None:
            overrides["attn_window_steps"] = args.window
        if args.chunk is not None:
            overrides["chunk_size"] = args.chunk
        cfg.model = small_policy_config(**overrides)
        if args.batch_size is None:
            cfg.batch_size = 4
    return cfg


def run_training(args: argparse.Namespace, entry: str = "train") -> dict:
    from spd_apps.policy_data import DatasetBatches
    from spd_policy.train import train

    if args.dataset is not None and args.synthetic:
        raise ValueError("give either --dataset or --synthetic, not both")
    if entry == "finetune" and args.init_from is None:
        raise ValueError("fine-tuning needs --from CKPT (a run folder or a checkpoint step folder)")
    cfg = training_config(args)
    data = None
    if args.dataset is not None:
        stats = Path(args.dataset) / "stats.json"
        if not stats.is_file():
            raise FileNotFoundError(
                f"{args.dataset} is not a training dataset (no stats.json); run `spd data build`"
            )
        data = DatasetBatches(
            args.dataset, cfg.model.seq_steps, cfg.batch_size, seed=cfg.seed, num_workers=args.workers
        )
        Path(cfg.run_dir).mkdir(parents=True, exist_ok=True)
        shutil.copyfile(stats, Path(cfg.run_dir) / NORM_STATS_JSON)
    elif entry == "train" and not args.synthetic:
        raise ValueError("give --dataset DIR (a training dataset) or --synthetic (the synthetic task)")
    if args.print_config:
        print(json.dumps(cfg.to_dict(), indent=2, default=str))
        return cfg.to_dict()
    summary = train(cfg, data)
    if not args.quiet:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    return summary


def run(args: argparse.Namespace) -> int:
    run_training(args, "train")
    return 0
