"""`spd train`: pre-train a policy with spd-policy's trainer on a training dataset (or the synthetic task).

    spd train --dataset runs/demo/dataset --small --steps 200 --run-dir runs/small
    spd train --synthetic --tiny --steps 200 --run-dir runs/tiny        CPU smoke run, no data
    spd train --dataset DATA --run-dir runs/pre                          the published 222M configuration
    spd train --dataset DATA --config experiment --chunk-size 32 --window 1 --run-dir runs/exp
                                     the CPU study's 1.82M model (trainable conv encoder), one w/c variant

`--config {published,small,experiment,tiny}` picks the model (`--small` = `--config small`); `--chunk-size`
{8, 32}, `--window` {1, 32} and `--execute-steps` are the ablation switches; all of them land in the run's
`config.json` (`model_preset`, `model`). Every spd-policy training flag applies (below); `--dataset` feeds spd-data's window loader
(`spd_data.policy_source`: windows of the model's `seq_steps`), whose normalisation statistics the
checkpoints carry (`norm_stats.json`), so that `spd deploy`, `spd eval` and `spd serve` normalise exactly as
training did. With `--dataset`, the training augmentations run on every batch on the training device
(object tint, background swap, left/right mirror, each with probability 0.5 per sample; `--p-tint`,
`--p-background`, `--p-mirror` set them, `--no-augment` turns them off); RUN_DIR/augment.json counts them.
`spd data preview-augment DATASET` shows what they do.
"""

from __future__ import annotations

import argparse
import json
import sys


def build_parser(prog: str, description: str) -> argparse.ArgumentParser:
    from spd_policy import train_parser as policy_parser

    p = policy_parser(prog)
    p.description = description + "\n" + (__doc__ or "")
    p.formatter_class = argparse.RawDescriptionHelpFormatter
    p.add_argument("--workers", type=int, default=0, help="loader worker processes (default 0)")
    return p


def run_training(args: argparse.Namespace, entry: str = "train") -> dict:
    from spd_data import policy_source
    from spd_policy import train_config_from_args, train_policy

    if args.dataset is not None and args.synthetic:
        raise ValueError("give either --dataset or --synthetic, not both")
    if args.data is not None:
        raise ValueError("spd train reads --dataset DIR (spd-data's loader); --data is spd-policy-train's")
    if entry == "finetune" and args.init_from is None:
        raise ValueError("fine-tuning needs --from CKPT (a run folder or a checkpoint step folder)")
    if entry == "train" and args.dataset is None and not args.synthetic:
        raise ValueError("give --dataset DIR (a training dataset) or --synthetic (the synthetic task)")
    cfg = train_config_from_args(args)
    if args.print_config:
        print(json.dumps(cfg.to_dict(), indent=2, default=str))
        return cfg.to_dict()
    data = None if args.dataset is None else policy_source(cfg, 0, 1, num_workers=args.workers)
    summary = train_policy(cfg, data)
    if not args.quiet:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    return summary


def run(args: argparse.Namespace) -> int:
    run_training(args, "train")
    return 0
