"""`spd finetune --from CKPT`: fine-tune a trained policy (spd-policy) on a task's dataset.

    spd finetune --from runs/pre --dataset runs/jenga --task jenga --task-steps jenga=2000 --run-dir runs/ft

Loads the checkpoint's EMA weights (`--init-weights model` for the raw ones), fresh optimisers at step 0;
every `spd train` flag applies.
"""

from __future__ import annotations

import argparse

from spd_apps import cmd_train


def build_parser(prog: str, description: str) -> argparse.ArgumentParser:
    p = cmd_train.build_parser(prog, description)
    p.description = description + "\n" + (__doc__ or "")
    return p


def run(args: argparse.Namespace) -> int:
    cmd_train.run_training(args, "finetune")
    return 0
