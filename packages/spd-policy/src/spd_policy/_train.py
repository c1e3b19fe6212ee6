"""Pre-training and fine-tuning of the policy.

    spd-policy-train --synthetic --tiny --steps 200 --run-dir runs/tiny        # CPU smoke run
    spd-policy-train --run-dir runs/pre --data my_loader:make_source           # one GPU
    torchrun --nproc-per-node 8 -m spd_policy._train --run-dir runs/pre ...     # DDP, same entry
    spd-policy-train --from runs/pre --task pour --task-steps pour=20000 --run-dir runs/pour   # fine-tune

Data: `--synthetic` uses :class:`spd_policy._synthetic.SyntheticTask`; `--data MODULE:FUNCTION` calls
`FUNCTION(train_config, rank, world_size)`, which returns an object with `batch(step)` (resumable,
bit-exact) or an iterable of mappings in the layout of :mod:`spd_policy._batch` (spd-data's loader:
`--data spd_data:policy_source --dataset DIR`, DIR in `train_config.dataset`).
Python callers pass `data=` to :func:`train` directly. A source with a `norm_stats` attribute (a
:class:`spd_policy._normalization.Normalization` or its JSON mapping) has it written into every checkpoint
(`norm_stats.json`), so the checkpoint alone runs the policy in joint units.

Augmentations: with `cfg.augment.enabled` (the default; `--no-augment` turns it off) and a data source that
has an `augment(batch, generator, probabilities)` hook (spd-data's loader does), every batch is copied to the
training device with its masks and instance kinds and augmented there, in the step's CUDA stream, before the
forward pass; each sample independently gets instance tint, background swap and left/right mirror with the
probabilities in `AugmentConfig`. The run's log counts them: `augment.json` in the run folder (samples seen
and samples that got each augmentation, rewritten at every log step), the progress line, and the summary.
The synthetic task has no such hook: it trains unaugmented, and the log says so.

Exact resume: every step seeds torch from (seed, step, rank), data come from `batch(step)`, and the
checkpoint holds the optimiser states and the EMA, so a run resumed from step k repeats the same
float operations as an uninterrupted one (bit-exact on the same device and software).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from torch import nn

from spd_policy._batch import PolicyBatch
from spd_policy._checkpoint import latest_checkpoint, load_model_weights, load_train_state, save_checkpoint
from spd_policy._ema import Ema
from spd_policy._errors import SpdPolicyError, UnknownChoiceError
from spd_policy._model import Policy, PolicyConfig, compile_regions, count_parameters, format_parameter_counts
from spd_policy._normalization import Normalization
from spd_policy._optim import OptimConfig, build_optimizers
from spd_policy._synthetic import SyntheticTask
from spd_policy._training_log import TrainingLog
from spd_policy._vision import PROVIDERS

ENCODER_MODES = ("online", "cached")
MODEL_PRESETS = ("published", "small", "experiment", "tiny")
"""`--config` names: `PolicyConfig()` and its `small()`, `experiment()`, `tiny()` class methods."""
AUGMENT_JSON = "augment.json"
"""Run-folder file counting the augmented samples (see `AugmentConfig`)."""


@dataclasses.dataclass
class AugmentConfig:
    """Training-time image/joint augmentations, applied by the data source's `augment` hook on the
    training device (spd-data: `spd_data._augment.augment_batch`). Each probability is per sample.

    The paper trains on randomised appearance for visual robustness (sim renders differ from the real
    cameras in colour and background) and uses the robot's left/right symmetry to double the data; the
    defaults give each of these to half the samples, so every batch mixes original and augmented views.
    """

    enabled: bool = True
    p_tint: float = 0.5
    """Colour randomisation: each object instance's RGB multiplied by a random gain in [0.5, 1.5]."""
    p_background: float = 0.5
    """Background randomisation: empty background and static geometry (table) get random procedural
    textures (the table's shading kept)."""
    p_mirror: float = 0.5
    """Left/right mirror: joints through spd-sim's mirror map, images flipped, wrist cameras swapped."""

    def probabilities(self) -> dict[str, float]:
        """{"tint": p, "background": p, "mirror": p}: what the data source's `augment` hook reads."""
        return {"tint": self.p_tint, "background": self.p_background, "mirror": self.p_mirror}

    def __post_init__(self) -> None:
        for name, p in self.probabilities().items():
            if not 0.0 <= float(p) <= 1.0:
                raise SpdPolicyError(f"augment.p_{name} = {p} is not a probability in [0, 1]")


@dataclasses.dataclass
class TrainConfig:
    """Everything a run needs besides the data."""

    run_dir: str = "runs/policy"
    task: str = "pretrain"
    steps: int = 100_000  # used when `task` has no entry in steps_per_task
    steps_per_task: dict[str, int] = dataclasses.field(default_factory=dict)  # e.g. {"pour": 20_000}
    batch_size: int = 64  # global; split over DDP ranks
    optim: OptimConfig = dataclasses.field(default_factory=OptimConfig)
    ema_half_life_steps: float = 20.0
    bf16: bool = True  # autocast on CUDA (CPU runs stay float32)
    compile: bool = False  # torch.compile the whole training forward
    # torch.compile only the frozen encoder's forward (static shapes); None: on CUDA (measured on an H200:
    # 947 vs 1,384 ms per published-config step), off on CPU (a long cold start for short runs)
    compile_encoder: bool | None = None
    # torch.compile each repeated block in place (model.compile_regions): trunk blocks, cross-attentions
    # and, unless compile_encoder, the encoder's blocks; a short cold start, fused forward and backward
    compile_blocks: bool = False
    # "online": the frozen encoder runs in every step, so every augmentation is drawn afresh each step;
    # "cached": the first `feature_pool_size` batches are augmented once (tint, background and mirror,
    # drawn as in online mode), encoded, and then cycled: a fixed pool of augmented variants, no new
    # draws after that (pixel augmentations cannot act on encoder features, and mirroring features alone
    # would not match the joints); 20.6 MB of bf16 features per 256-step sample.
    encoder_mode: str = "online"
    feature_pool_size: int = 16
    seed: int = 0
    log_every: int = 10
    ckpt_every: int = 1000
    init_from: str | None = None  # fine-tune: checkpoint (run or step folder) to start from
    init_weights: str = "ema"  # which weights of init_from: "ema" or "model"
    resume: bool = True  # continue from run_dir's latest checkpoint if there is one
    device: str = "auto"
    quiet: bool = False
    dataset: str | None = None  # dataset folder for the `--data` source (spd_data:policy_source)
    # which MODEL_PRESETS entry `model` was built from on the command line (`--config`), for the record;
    # None when the caller built `model` itself (the model's own numbers are in `model` either way)
    model_preset: str | None = None
    model: PolicyConfig = dataclasses.field(default_factory=PolicyConfig)
    augment: AugmentConfig = dataclasses.field(default_factory=AugmentConfig)

    @property
    def total_steps(self) -> int:
        return self.steps_per_task.get(self.task, self.steps)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        d = dict(d)
        d["model"] = PolicyConfig.from_dict(d["model"])
        optim = dict(d.get("optim", {}))
        if "adam_betas" in optim:
            optim["adam_betas"] = tuple(optim["adam_betas"])
        d["optim"] = OptimConfig(**optim)
        d["augment"] = AugmentConfig(**d.get("augment", {}))
        return cls(**d)


@dataclasses.dataclass
class Distributed:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def setup_distributed(device: torch.device) -> Distributed:
    """torchrun sets WORLD_SIZE/RANK/LOCAL_RANK; then join the process group (NCCL on CUDA, else gloo)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Distributed()
    import torch.distributed as dist

    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")
    return Distributed(dist.get_rank(), dist.get_world_size(), int(os.environ.get("LOCAL_RANK", "0")))


def pick_device(name: str, dist_info: Distributed | None = None) -> torch.device:
    if name == "auto":
        if torch.cuda.is_available():
            local = int(os.environ.get("LOCAL_RANK", "0"))
            return torch.device("cuda", local)
        return torch.device("cpu")
    return torch.device(name)


class BatchSource:
    """Uniform access to data: `get(step) -> PolicyBatch` on the training device, augmented there when
    `augment` is enabled and the data has an `augment` hook (see the module docstring)."""

    def __init__(
        self,
        data: Any,
        device: torch.device,
        augment: AugmentConfig | None = None,
        seed: int = 0,
        rank: int = 0,
    ) -> None:
        self.device = device
        self._batch_fn: Callable[[int], Any] | None = getattr(data, "batch", None)
        self._iter = None if self._batch_fn is not None else iter(data)
        self._checked = False
        hook = getattr(data, "augment", None)
        self.augment = augment if (augment is not None and augment.enabled and hook is not None) else None
        self._augment_fn = hook if self.augment is not None else None
        self.seed, self.rank = seed, rank
        self.samples = 0
        """Samples delivered (augmented or not) since this source started."""
        self.counts = torch.zeros(3, dtype=torch.int64, device=device)
        """Samples that got (tint, background, mirror), accumulated on the device (read when logging)."""
        self._gen = torch.Generator(device=device) if self._augment_fn is not None else None

    def get(self, step: int) -> PolicyBatch:
        raw = self._batch_fn(step) if self._batch_fn is not None else next(self._iter)
        if self._augment_fn is None or isinstance(raw, PolicyBatch):
            batch = raw if isinstance(raw, PolicyBatch) else PolicyBatch.from_mapping(raw)
            batch = batch.to(self.device, non_blocking=True)
        else:
            mapping = {
                k: torch.as_tensor(v).to(self.device, non_blocking=True)
                for k, v in raw.items()
                if isinstance(v, torch.Tensor) or hasattr(v, "__array__")
            }
            self._gen.manual_seed(((self.seed * 1_000_003 + step) * 64 + self.rank) ^ 0x5DEECE66D)
            mapping, counts = self._augment_fn(mapping, self._gen, self.augment.probabilities())
            self.counts += torch.stack([counts["tint"], counts["background"], counts["mirror"]])
            batch = PolicyBatch.from_mapping(mapping)
        self.samples += batch.batch_size
        return batch

    def augment_report(self) -> dict[str, Any]:
        """Counts for the run's log (reads the device counters: call at log time)."""
        if self.augment is None:
            return {"enabled": False, "samples": self.samples}
        tint, background, mirror = (int(x) for x in self.counts.tolist())
        return {
            "enabled": True,
            "probabilities": self.augment.probabilities(),
            "samples": self.samples,
            "tint": tint,
            "background": background,
            "mirror": mirror,
        }


class FeaturePool:
    """encoder_mode="cached": encode the first `size` batches once, then cycle them."""

    def __init__(self, source: BatchSource, model: Policy, size: int) -> None:
        self.source = source
        self.pool: list[PolicyBatch] = []
        for i in range(size):
            b = source.get(i)
            if b.image_features is None:
                with _autocast(source.device, True):
                    feats = model.encode_images(b.images).to(torch.bfloat16)
                b = dataclasses.replace(b, image_features=feats, images=None)
            self.pool.append(b)

    def get(self, step: int) -> PolicyBatch:
        return self.pool[step % len(self.pool)]

    def augment_report(self) -> dict[str, Any]:
        """The pool's augmentations: drawn once per pooled batch, then repeated (no fresh draws)."""
        report = self.source.augment_report()
        report["mode"] = "cached: augmentations drawn once per pooled batch, then repeated"
        report["pool_batches"] = len(self.pool)
        return report


def _autocast(device: torch.device, enabled: bool):
    if enabled and device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def _load_data(spec: str, cfg: TrainConfig, dist_info: Distributed) -> Any:
    if ":" not in spec:
        raise SpdPolicyError(f"--data expects MODULE:FUNCTION (e.g. spd_data:policy_source), got {spec!r}")
    mod, fn = spec.split(":", 1)
    return getattr(importlib.import_module(mod), fn)(cfg, dist_info.rank, dist_info.world_size)


def data_normalization(data: Any) -> Normalization | None:
    """The data source's `norm_stats` (a Normalization or its JSON mapping), or None if it has none."""
    stats = getattr(data, "norm_stats", None)
    if stats is None or isinstance(stats, Normalization):
        return stats
    return Normalization.from_json(stats)


def seed_step(seed: int, step: int, rank: int) -> None:
    torch.manual_seed((seed * 1_000_003 + step) * 64 + rank)


class Trainer:
    """One training run; `run()` trains to cfg.total_steps, checkpointing and logging on the way."""

    def __init__(self, cfg: TrainConfig, data: Any = None) -> None:
        if cfg.encoder_mode not in ENCODER_MODES:
            raise UnknownChoiceError("encoder_mode", cfg.encoder_mode, ENCODER_MODES)
        if cfg.encoder_mode == "cached" and cfg.model.vision.trainable:
            raise SpdPolicyError(
                f"encoder_mode='cached' encodes a pool of batches once, which would never train the "
                f"{cfg.model.vision.provider!r} encoder: use encoder_mode='online' (--encoder-mode online)"
            )
        self.cfg = cfg
        self.device = pick_device(cfg.device)
        self.compile_encoder = (
            self.device.type == "cuda" if cfg.compile_encoder is None else bool(cfg.compile_encoder)
        )
        self.dist = setup_distributed(self.device)
        if self.device.type == "cuda" and self.device.index is not None:
            torch.cuda.set_device(self.device)
        torch.manual_seed(cfg.seed)
        with torch.device(self.device):  # initialise in place (222M parameters)
            self.model = Policy(cfg.model)
        if cfg.init_from is not None:
            load_model_weights(self.model, cfg.init_from, which=cfg.init_weights)
        self.optimizers = build_optimizers(self.model, cfg.optim)
        self.ema = Ema(self.model, cfg.ema_half_life_steps)
        self.step = 0
        self._validated = False
        self.resumed_from: Path | None = None
        ckpt = latest_checkpoint(cfg.run_dir) if cfg.resume else None
        if ckpt is not None:
            self._resume(ckpt)
        self.start_step = self.step
        """The step this run started from (0 unless resumed): augment.json counts from there."""
        per_rank = max(1, cfg.batch_size // self.dist.world_size)
        if data is None:
            data = SyntheticTask(cfg.model, per_rank, seed=cfg.seed, rank=self.dist.rank, device=self.device)
        self.norm_stats = data_normalization(data)
        if self.norm_stats is not None and self.norm_stats.dim != cfg.model.action_dim:
            raise SpdPolicyError(
                f"the data's normalisation has {self.norm_stats.dim} joints, the model {cfg.model.action_dim}"
            )
        self.source: BatchSource | FeaturePool = BatchSource(
            data, self.device, cfg.augment, seed=cfg.seed, rank=self.dist.rank
        )
        self.augment_note = _augment_note(cfg, data, self.source)
        if cfg.encoder_mode == "cached":
            self.source = FeaturePool(self.source, self.model, cfg.feature_pool_size)
        self.train_model: nn.Module = self.model
        if self.dist.world_size > 1:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.train_model = DistributedDataParallel(self.model, device_ids=ids)
        if cfg.compile_blocks:
            compile_regions(self.model, encoder=not self.compile_encoder)  # module tree unchanged
        if self.compile_encoder:
            enc = self.model.encoder
            enc.forward = torch.compile(enc.forward, dynamic=False)  # module tree (and checkpoints) unchanged
        if cfg.compile:
            self.train_model = torch.compile(self.train_model)
        self.log = TrainingLog(
            cfg.run_dir, cfg.total_steps, self.step, quiet=cfg.quiet or not self.dist.is_main
        )
        if not cfg.quiet and self.dist.is_main:
            print(
                f"parameters: {format_parameter_counts(count_parameters(self.model))} | task {cfg.task}: "
                f"{cfg.total_steps} steps from step {self.step} | {self.device} x {self.dist.world_size}",
                file=sys.stderr,
                flush=True,
            )
            print(f"augmentations: {self.augment_note}", file=sys.stderr, flush=True)

    def _resume(self, folder: Path) -> None:
        state = load_train_state(folder)
        load_model_weights(self.model, folder, which="model")
        for opt, sd in zip(self.optimizers, state["optimizers"], strict=True):
            opt.load_state_dict(sd)
        self.ema.load_state_dict(state["ema"])
        self.step = int(state["step"])
        self.resumed_from = folder

    def train_step(self) -> float:
        cfg = self.cfg
        seed_step(cfg.seed, self.step, self.dist.rank)
        batch = self.source.get(self.step)
        if not self._validated:
            self._validated = True
            batch.validate(
                joint_dim=cfg.model.action_dim,
                n_cameras=cfg.model.n_cameras,
                image_hw=cfg.model.image_hw,
                image_every_steps=cfg.model.image_every_steps,
                n_steps=cfg.model.seq_steps,
            )
        self.model.train()
        with _autocast(self.device, cfg.bf16):
            out = self.train_model(batch)
        loss = out["loss"]
        loss.backward()
        if cfg.optim.grad_clip_norm > 0:
            torch.nn.utils.clip_grad_norm_(
                [p for p in self.model.parameters() if p.grad is not None], cfg.optim.grad_clip_norm
            )
        for opt in self.optimizers:
            opt.step()
            opt.zero_grad(set_to_none=True)
        self.ema.update(self.model)
        self.step += 1
        return float(loss.detach())

    def _mean_over_ranks(self, value: float) -> float:
        """The mean of a per-rank scalar over all DDP ranks (the loss of the global batch)."""
        if self.dist.world_size == 1:
            return value
        t = torch.tensor([value], dtype=torch.float64, device=self.device)
        torch.distributed.all_reduce(t)
        return float(t) / self.dist.world_size

    def save(self) -> Path | None:
        if not self.dist.is_main:
            return None
        cfg = self.cfg
        return save_checkpoint(
            cfg.run_dir,
            self.step,
            self.model,
            self.ema.state_dict(),
            self.optimizers,
            {"train": cfg.to_dict()},
            include_encoder=cfg.model.vision.checkpoint_path is None,
            norm_stats=self.norm_stats,
        )

    def run(self) -> dict:
        cfg = self.cfg
        total = cfg.total_steps
        t0, first = time.perf_counter(), self.step
        loss = math.nan
        while self.step < total:
            loss = self.train_step()
            if self.step % cfg.log_every == 0 or self.step == total:
                loss = self._mean_over_ranks(loss)
                if self.dist.is_main:  # one writer of loss.csv: the global-batch loss
                    self.log.log(self.step, loss, cfg.optim.lr)
                    self.write_augment_log()
            if self.step % cfg.ckpt_every == 0 and self.step < total:
                self.save()
                if self.dist.is_main:
                    self.log.plot_if_installed()
        folder = self.save()
        augment = self.write_augment_log() if self.dist.is_main else None
        if self.dist.is_main:
            self.log.plot_if_installed()
        wall = time.perf_counter() - t0
        return {
            "run_dir": str(cfg.run_dir),
            "task": cfg.task,
            "steps": self.step,
            "final_loss": loss,
            "steps_per_s": (self.step - first) / max(wall, 1e-9),
            "checkpoint": str(folder) if folder else None,
            "loss_csv": str(self.log.csv_path),
            "loss_png": str(self.log.png_path),
            "augment": augment,
        }

    def write_augment_log(self) -> dict[str, Any]:
        """Rewrite run_dir/augment.json: samples seen and samples per augmentation (rank 0's share)."""
        report = {
            "step": self.step,
            "from_step": self.start_step,
            "encoder_mode": self.cfg.encoder_mode,
            "note": self.augment_note,
            **self.source.augment_report(),
        }
        path = Path(self.cfg.run_dir) / AUGMENT_JSON
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(report, indent=1))
        os.replace(tmp, path)
        if not self.cfg.quiet and report.get("enabled"):
            print(
                f"augmented samples: tint {report['tint']}, background {report['background']}, "
                f"mirror {report['mirror']} of {report['samples']}",
                file=sys.stderr,
                flush=True,
            )
        return report


def _augment_note(cfg: TrainConfig, data: Any, source: BatchSource) -> str:
    """One line for the log: which augmentations run, and what the cached-feature mode can do."""
    if not cfg.augment.enabled:
        return "off (--no-augment)"
    if source.augment is None:
        return (
            f"none: the data source ({type(data).__name__}) has no augment hook (the synthetic task has none)"
        )
    probs = ", ".join(f"{k} p={v:g}" for k, v in cfg.augment.probabilities().items())
    if cfg.encoder_mode == "cached":
        return (
            f"{probs}; cached-feature mode: drawn once for each of the {cfg.feature_pool_size} pooled "
            "batches before encoding, then repeated (no fresh draws; use --encoder-mode online for them)"
        )
    return f"{probs}; drawn afresh for every batch on {source.device}"


def train(cfg: TrainConfig, data: Any = None) -> dict:
    """Train (or fine-tune, with cfg.init_from) and return a summary dict."""
    return Trainer(cfg, data).run()


# ----------------------------------------------------------------------------------------------
# Command line


def build_parser(prog: str = "spd-policy-train") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("--run-dir", default="runs/policy")
    p.add_argument("--task", default="pretrain")
    p.add_argument("--steps", type=int, default=None, help="steps when --task has no --task-steps entry")
    p.add_argument("--task-steps", action="append", default=[], metavar="TASK=N", help="per-task step count")
    p.add_argument("--batch-size", type=int, default=None)
    p.add_argument("--lr", type=float, default=None)
    p.add_argument(
        "--config",
        choices=MODEL_PRESETS,
        default=None,
        help="model configuration: published (222M, frozen DINOv3; the default), small (0.54M, CPU demos), "
        "experiment (1.82M with the trainable conv encoder: the CPU study), tiny (tests)",
    )
    p.add_argument(
        "--window", type=int, choices=(1, 32), default=None, help="attention window w [steps] (ablation)"
    )
    p.add_argument(
        "--chunk-size",
        "--chunk",
        dest="chunk",
        type=int,
        choices=(8, 32),
        default=None,
        help="action chunk size c (ablation); the first --execute-steps of each chunk are executed",
    )
    p.add_argument(
        "--execute-steps",
        type=int,
        default=None,
        help="actions executed per chunk (default 8: re-plan on every image step; 32 with --chunk-size 32: "
        "whole chunks open loop)",
    )
    p.add_argument("--encoder-mode", choices=ENCODER_MODES, default="online")
    p.add_argument(
        "--vision-checkpoint", default=None, help="local DINOv3 ViT-B/16 weights (.safetensors/.pth)"
    )
    p.add_argument(
        "--vision-provider",
        choices=PROVIDERS,
        default=None,
        help="image encoder (default: the --config's; published: native DINOv3, experiment: conv)",
    )
    p.add_argument("--compile", action="store_true", help="torch.compile the training forward")
    p.add_argument(
        "--compile-encoder",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="torch.compile the frozen encoder only (default: on CUDA)",
    )
    p.add_argument(
        "--compile-blocks",
        action="store_true",
        help="torch.compile each trunk block, cross-attention and (without --compile-encoder) encoder block",
    )
    p.add_argument("--no-bf16", action="store_true")
    p.add_argument(
        "--synthetic", action="store_true", help="train on the synthetic task (the default without --data)"
    )
    p.add_argument("--data", default=None, metavar="MODULE:FUNCTION")
    p.add_argument(
        "--dataset", default=None, metavar="DIR", help="dataset folder for --data (train_config.dataset)"
    )
    p.add_argument(
        "--from", dest="init_from", default=None, metavar="CKPT", help="fine-tune from a checkpoint"
    )
    p.add_argument("--init-weights", choices=("ema", "model"), default="ema")
    p.add_argument("--tiny", action="store_true", help="= --config tiny (tests, CPU smoke runs)")
    p.add_argument("--small", action="store_true", help="= --config small (CPU demos at 168x224)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--log-every", type=int, default=10)
    p.add_argument("--ckpt-every", type=int, default=1000)
    p.add_argument("--no-resume", action="store_true")
    p.add_argument("--device", default="auto")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--print-config", action="store_true", help="print the resolved config as JSON and exit")
    p.add_argument(
        "--no-augment",
        action="store_true",
        help="turn the training augmentations off (tint, background, mirror)",
    )
    for name, what in (
        ("tint", "object colour tint"),
        ("background", "background swap"),
        ("mirror", "mirror"),
    ):
        p.add_argument(
            f"--p-{name}",
            type=float,
            default=None,
            metavar="P",
            help=f"per-sample probability of the {what} (default {getattr(AugmentConfig, 'p_' + name)})",
        )
    return p


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    model_kw: dict[str, Any] = {}
    if args.window is not None:
        model_kw["attn_window_steps"] = args.window
    if args.chunk is not None:
        model_kw["chunk_size"] = args.chunk
    if getattr(args, "execute_steps", None) is not None:
        model_kw["execute_steps"] = args.execute_steps
    preset = _model_preset(args)
    model = {
        "published": PolicyConfig,
        "small": PolicyConfig.small,
        "experiment": PolicyConfig.experiment,
        "tiny": PolicyConfig.tiny,
    }[preset](**model_kw)
    vision_kw: dict[str, Any] = {"checkpoint_path": args.vision_checkpoint}
    if args.vision_provider is not None:
        vision_kw["provider"] = args.vision_provider
    model.vision = dataclasses.replace(model.vision, **vision_kw)  # validated again (conv: no checkpoint)
    task_steps = {}
    for item in args.task_steps:
        name, _, n = item.partition("=")
        if not n.isdigit():
            raise SpdPolicyError(f"--task-steps expects TASK=N, got {item!r}")
        task_steps[name] = int(n)
    cfg = TrainConfig(
        run_dir=args.run_dir,
        task=args.task,
        steps_per_task=task_steps,
        encoder_mode=args.encoder_mode,
        compile=args.compile,
        compile_encoder=args.compile_encoder,
        compile_blocks=args.compile_blocks,
        bf16=not args.no_bf16,
        init_from=args.init_from,
        init_weights=args.init_weights,
        seed=args.seed,
        log_every=args.log_every,
        ckpt_every=args.ckpt_every,
        resume=not args.no_resume,
        device=args.device,
        quiet=args.quiet,
        dataset=args.dataset,
        model_preset=preset,
        model=model,
        augment=AugmentConfig(
            enabled=not getattr(args, "no_augment", False),
            **{
                f"p_{n}": getattr(args, f"p_{n}")
                for n in ("tint", "background", "mirror")
                if getattr(args, f"p_{n}", None) is not None
            },
        ),
    )
    if args.steps is not None:
        cfg.steps = args.steps
    if args.batch_size is not None:
        cfg.batch_size = args.batch_size
    else:
        cfg.batch_size = PRESET_BATCH_SIZE.get(preset, cfg.batch_size)
    if args.lr is not None:
        cfg.optim.lr = args.lr
    return cfg


PRESET_BATCH_SIZE = {"tiny": 8, "small": 4, "experiment": 8}
"""Default global batch size of a `--config` (the published one keeps TrainConfig's 64)."""


def _model_preset(args: argparse.Namespace) -> str:
    """The MODEL_PRESETS entry of `--config`, `--tiny` or `--small` (aliases); conflicting ones raise."""
    if args.tiny and args.small:
        raise SpdPolicyError("give --tiny or --small, not both")
    alias = "tiny" if args.tiny else "small" if args.small else None
    chosen = getattr(args, "config", None)
    if alias is not None and chosen not in (None, alias):
        raise SpdPolicyError(f"--{alias} is --config {alias}; it contradicts --config {chosen}")
    return chosen or alias or "published"


def main(argv: list[str] | None = None, data: Any = None) -> dict:
    """`spd train` / `spd-policy-train`. Returns the run summary (also printed as JSON unless --quiet)."""
    args = build_parser().parse_args(argv)
    cfg = config_from_args(args)
    if args.dataset is not None and args.data is None and data is None:
        raise SpdPolicyError(
            "--dataset DIR is read by a --data source: give --data MODULE:FUNCTION too "
            "(spd-data's window loader: --data spd_data:policy_source)"
        )
    if args.print_config:
        print(json.dumps(cfg.to_dict(), indent=2, default=str))
        return cfg.to_dict()
    if data is None and args.data is not None:
        data = _load_data(args.data, cfg, setup_distributed(pick_device(cfg.device)))
    summary = train(cfg, data)
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        torch.distributed.destroy_process_group()
    if not args.quiet and int(os.environ.get("RANK", "0")) == 0:
        print(json.dumps(summary, indent=2))
    return summary


def _cli() -> None:
    main(sys.argv[1:])


if __name__ == "__main__":
    _cli()
