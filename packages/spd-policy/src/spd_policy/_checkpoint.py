"""Checkpoints: a folder per step, written completely before `latest` points at it.

run_dir/checkpoints/step_00001000/
    model.safetensors    trainable + buffer weights (the frozen encoder too, unless it is loaded
                         from VisionConfig.checkpoint_path; the trainable conv encoder always)
    ema.safetensors      EMA of the trainable weights (use these for inference)
    train_state.pt       optimiser states, step, loss-log position
    config.json          TrainConfig and PolicyConfig as JSON
    norm_stats.json      the data's per-joint normalisation (`spd_policy._normalization`), when the data
                         source gave one (`norm_stats`); the synthetic task has none
run_dir/checkpoints/latest   text: the name of the newest complete folder
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from spd_policy._errors import CheckpointError
from spd_policy._normalization import NORM_STATS_JSON, Normalization


def _model_tensors(model: nn.Module, include_encoder: bool) -> dict[str, torch.Tensor]:
    sd = model.state_dict()
    return {
        k: v.detach().contiguous().cpu()
        for k, v in sd.items()
        if include_encoder or not k.startswith("encoder.")
    }


def save_checkpoint(
    run_dir: str | Path,
    step: int,
    model: nn.Module,
    ema_state: dict[str, torch.Tensor],
    optimizers: list[torch.optim.Optimizer],
    config: dict,
    extra: dict | None = None,
    include_encoder: bool = True,
    norm_stats: Normalization | None = None,
) -> Path:
    """Write one checkpoint folder (with `norm_stats.json` when given), then point `latest` at it."""
    root = Path(run_dir) / "checkpoints"
    folder = root / f"step_{step:08d}"
    folder.mkdir(parents=True, exist_ok=True)
    save_file(_model_tensors(model, include_encoder), str(folder / "model.safetensors"))
    save_file({k: v.contiguous().cpu() for k, v in ema_state.items()}, str(folder / "ema.safetensors"))
    torch.save(
        {"step": step, "optimizers": [o.state_dict() for o in optimizers], "extra": extra or {}},
        folder / "train_state.pt",
    )
    (folder / "config.json").write_text(json.dumps(config, indent=2, default=str))
    if norm_stats is not None:
        norm_stats.write(folder / NORM_STATS_JSON)
    tmp = root / "latest.tmp"
    tmp.write_text(folder.name)
    os.replace(tmp, root / "latest")
    return folder


def resolve_checkpoint(path: str | Path) -> Path:
    """A run folder, its checkpoints/ folder or a step folder -> the step folder."""
    path = Path(path)
    for cand in (path / "checkpoints" / "latest", path / "latest"):
        if cand.exists():
            return cand.parent / cand.read_text().strip()
    if (path / "model.safetensors").exists():
        return path
    raise CheckpointError(
        f"no checkpoint at {path}: expected a step folder with model.safetensors, or a run folder "
        f"with checkpoints/latest"
    )


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    marker = Path(run_dir) / "checkpoints" / "latest"
    return marker.parent / marker.read_text().strip() if marker.exists() else None


def load_model_weights(model: nn.Module, folder: str | Path, which: str = "model") -> None:
    """Load `model.safetensors` (which="model") or the EMA weights (which="ema") into `model`."""
    folder = resolve_checkpoint(folder)
    sd = load_file(str(folder / "model.safetensors"))
    if which == "ema":
        sd.update(load_file(str(folder / "ema.safetensors")))
    elif which != "model":
        from spd_policy._errors import UnknownChoiceError

        raise UnknownChoiceError("checkpoint weights", which, ("model", "ema"))
    own = model.state_dict()
    # a frozen encoder's weights may come from its own checkpoint_path; a trained one's only from here
    frozen_encoder = not getattr(getattr(model, "encoder", None), "trainable", False)
    missing = [k for k in own if k not in sd and not (frozen_encoder and k.startswith("encoder."))]
    unexpected = [k for k in sd if k not in own]
    if missing or unexpected:
        raise CheckpointError(
            f"{folder} does not match the model: missing {missing[:5]}, unexpected {unexpected[:5]}"
        )
    model.load_state_dict(sd, strict=False)


def load_policy(path: str | Path, which: str = "ema", device: str | torch.device = "cpu"):
    """Rebuild the Policy of a checkpoint from its config.json and load its EMA (default) or raw weights."""
    from spd_policy._model import Policy, PolicyConfig

    folder = resolve_checkpoint(path)
    cfg = PolicyConfig.from_dict(json.loads((folder / "config.json").read_text())["train"]["model"])
    with torch.device(device):
        model = Policy(cfg)
    load_model_weights(model, folder, which=which)
    return model.eval()


def load_normalization(path: str | Path) -> Normalization:
    """The normalisation a checkpoint (run folder or step folder) was trained with (`norm_stats.json`)."""
    folder = resolve_checkpoint(path)
    file = folder / NORM_STATS_JSON
    if not file.is_file():
        raise CheckpointError(
            f"{folder} has no {NORM_STATS_JSON}: it was trained on data without normalisation statistics "
            "(the synthetic task) or before checkpoints carried them; give the statistics explicitly"
        )
    return Normalization.read(file)


def load_train_state(folder: str | Path) -> dict:
    folder = resolve_checkpoint(folder)
    return {
        **torch.load(folder / "train_state.pt", map_location="cpu", weights_only=False),
        "ema": load_file(str(folder / "ema.safetensors")),
        "config": json.loads((folder / "config.json").read_text()),
        "folder": folder,
    }
