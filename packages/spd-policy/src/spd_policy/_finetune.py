"""Fine-tuning: the training entry point with a required `--from CKPT`.

    spd-policy-finetune --from runs/pre --task pour --task-steps pour=20000 --run-dir runs/pour

Loads the checkpoint's EMA weights (or `--init-weights model`), starts fresh optimisers at step 0
and trains `--task`'s step count. Everything else is :mod:`spd_policy._train`.
"""

from __future__ import annotations

import sys
from typing import Any

from spd_policy import _train as _train
from spd_policy._errors import SpdPolicyError


def main(argv: list[str] | None = None, data: Any = None) -> dict:
    """`spd finetune --from CKPT ...`. Same flags as `spd train`; --from is required."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if "--from" not in argv and not any(a.startswith("--from=") for a in argv):
        raise SpdPolicyError("fine-tuning needs --from CKPT (a run folder or a checkpoint step folder)")
    return _train.main(argv, data=data)


def _cli() -> None:
    main(sys.argv[1:])


if __name__ == "__main__":
    _cli()
