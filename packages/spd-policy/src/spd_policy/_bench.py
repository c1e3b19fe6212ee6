"""Benchmarks of the published configuration: training step, tokens/s, MFU, inference latency.

    spd-policy-bench --json                  # GPU training + GPU and CPU inference (CPU inference only without CUDA)
    spd bench policy --json                  # the same through the app
    spd-policy-bench --tiny --json           # seconds-long smoke run of every code path
    spd-policy-bench --config experiment --cpu-train --batch-size 8 --json   # the CPU study's model on the CPU

What is measured (defaults):
- training: `Trainer.train_step` (forward, backward, clip, Muon + AdamW, EMA) of the published model at
  batch 64 (256 steps, 6,144 images of 168 x 224 per batch) on synthetic data already on the device, bf16
  autocast, FlexAttention. Variants: "online" (the frozen encoder runs every step) and "cached"
  (precomputed bf16 patch features).
- MFU = model FLOPs per step / step time / peak. Model FLOPs are counted analytically
  (:func:`count_flops`): matrix products of the frozen encoder's forward (x1), and of every trainable
  part's forward and backward (x3; the trainable conv encoder is one of them), attention counting only
  the unmasked query-key pairs. Peak: the
  dense bf16 rate of the device's datasheet (H100 SXM and H200: 989 TFLOP/s).
- inference: :class:`InferenceEngine` at batch 1 with CPU-side inputs, the time to return to the caller:
  per tick (two tokens appended to the cache), per chunk (three camera encodes, pooling, cache append,
  10 Euler steps and the 8 actions copied back to the CPU). CUDA graphs on GPU.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import torch

from spd_policy._batch import PolicyBatch
from spd_policy._inference import InferenceEngine
from spd_policy._model import Policy, PolicyConfig, count_parameters, dense_mask
from spd_policy._synthetic import SyntheticTask

CONFIGS = {
    "published": PolicyConfig,
    "small": PolicyConfig.small,
    "experiment": PolicyConfig.experiment,
    "tiny": PolicyConfig.tiny,
}
"""`--config` names (as `spd train --config`)."""
CONFIG_NOTES = {
    "published": "published (222M: ViT-B/16 + 8-block trunk + action expert)",
    "experiment": "experiment (1.82M, all trained: conv encoder + 4-block trunk + action expert)",
}
PEAK_BF16_DENSE_FLOPS = {"H100": 989e12, "H200": 989e12, "A100": 312e12}
"""Datasheet dense bf16 tensor-core rates (H100 SXM 989 TFLOP/s; H200 has the same compute)."""


def peak_flops(device_name: str) -> float | None:
    for key, value in PEAK_BF16_DENSE_FLOPS.items():
        if key in device_name:
            return value
    return None


def count_flops(cfg: PolicyConfig, batch_size: int) -> dict[str, float]:
    """Analytic matmul FLOPs (2 per multiply-add) of one training step; see the module docstring."""
    B, D, L = batch_size, cfg.d_model, cfg.n_layer
    v = cfg.vision
    E, P = v.embed_dim, v.n_patches
    if v.trainable:  # the conv encoder: its convolutions, forward and backward like the rest
        from spd_policy._conv_encoder import ConvEncoder

        with torch.device("meta"):
            per_image_conv = ConvEncoder(v).flops_per_frame()
    S, K, Q, c, T = cfg.n_image_steps, cfg.n_cameras, cfg.n_pool_queries, cfg.chunk_size, cfg.seq_steps
    A = cfg.action_dim
    n_vit = P + 1 + v.n_registers
    h_vit = int(E * v.mlp_ratio)
    per_image = v.depth * (2 * n_vit * (4 * E * E + 2 * E * h_vit) + 4 * n_vit * n_vit * E)
    per_image += 2 * P * 3 * v.patch_size**2 * E
    if v.trainable:
        per_image = per_image_conv
    encoder = B * S * K * per_image
    per_frame_xattn = 2 * (2 * Q * D * D) + 2 * (P * E * 2 * D) + 4 * Q * P * D
    pooling = B * S * K * per_frame_xattn * (1 + len(cfg.xattn_after))
    n_obs, n_act = 2 * T + S * K * Q, S * c
    per_token = 2 * (4 * D * D + 2 * D * cfg.mlp_ratio * D)
    trunk = B * ((L - 1) * n_obs * per_token + n_obs * 2 * 3 * D * D + L * n_act * per_token)
    # unmasked query-key pairs of one regular window
    model_meta = _regular_meta(cfg)
    mask = dense_mask(model_meta, model_meta.pos_steps.shape[1])[0, 0]
    pairs_all, pairs_act = float(mask.sum()), float(mask[n_obs:].sum())
    attention = B * 4 * D * ((L - 1) * pairs_all + pairs_act)
    io = B * 2 * (2 * T * A * D + S * K * Q * D * D + 2 * n_act * A * D)
    io += B * 2 * (S * (cfg.fourier_dim * D + D * D) + c * (cfg.chunk_pos_dim * D + D * D))
    trainable = pooling + trunk + attention + io + (encoder if v.trainable else 0)
    return {
        "encoder_forward_flops": float(encoder),
        "trainable_forward_flops": float(trainable),
        "train_step_flops": float((0 if v.trainable else encoder) + 3 * trainable),
        "tokens_per_window": float(n_obs + n_act),
    }


def _regular_meta(cfg: PolicyConfig):
    from spd_policy._model import TokenLayout, TokenMeta

    lay = TokenLayout.build(cfg)
    steps = torch.cat((lay.obs_step, lay.act_step))
    n_o = lay.obs_step.numel()
    return TokenMeta(
        pos_steps=steps.float()[None],
        is_obs=torch.arange(steps.numel()) < n_o,
        group=torch.cat((torch.full_like(lay.obs_step, -1), lay.act_group)),
        valid=torch.ones(1, steps.numel(), dtype=torch.bool),
        window_steps=cfg.attn_window_steps,
    )


def _stats(samples_ms: list[float]) -> dict[str, float]:
    x = torch.tensor(samples_ms, dtype=torch.float64)
    return {
        "p50": float(x.quantile(0.5)),
        "p99": float(x.quantile(0.99)),
        "mean": float(x.mean()),
        "n": len(samples_ms),
    }


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


ENGINE_VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},  # CUDA: bf16 weight copy + CUDA graphs
    "graphs": {"cast_weights": False, "compile": False},  # autocast casts the weights in every call
    "graphs+cast": {"compile": False},  # bf16 weight copy, eager programs in CUDA graphs
    "compiled": {"compile": True},  # + compiled regions captured in the graphs (opt-in)
}
"""Engine options the bench can compare on GPU (`--engine-variants`); "graphs" is the engine before
the bf16 weight copy and the compiled regions."""


def _engine(model: Policy, **kwargs) -> tuple[InferenceEngine, dict[str, Any]]:
    info: dict[str, Any] = {}
    t0 = time.perf_counter()
    try:
        engine = InferenceEngine(model, batch_size=1, **kwargs)
    except Exception as e:  # graph capture failed: measure eager and say so
        info["cuda_graph_error"] = f"{type(e).__name__}: {e}"
        engine = InferenceEngine(
            model, batch_size=1, **{**kwargs, "use_cuda_graphs": False, "compile": False}
        )
    info["build_s"] = time.perf_counter() - t0
    info["cuda_graphs"] = bool(engine._graphs)
    info["compiled"] = engine.compile
    info["cast_weights"] = engine.cast_weights
    if engine.compile_error:
        info["compile_error"] = engine.compile_error
    return engine, info


def _stream_inputs(cfg: PolicyConfig, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    images = torch.randint(0, 255, (1, cfg.n_cameras, 3, *cfg.image_hw), dtype=torch.uint8, generator=g)
    proprio = torch.randn(1, cfg.proprio_dim, generator=g)
    return images, proprio


def engine_agreement(
    model: Policy, engines: dict[str, InferenceEngine], n_chunks: int = 4
) -> dict[str, float]:
    """Relative error ||a - ref|| / ||ref|| of each engine's actions against a float32 engine (same model,
    inputs and noise, no casts, no compile) over `n_chunks` chunks; engines are reset afterwards."""
    cfg = model.cfg
    device = next(model.parameters()).device
    ref_engine = InferenceEngine(model, batch_size=1, autocast_dtype=None, cast_weights=False, compile=False)
    g = torch.Generator().manual_seed(1)
    frames = torch.randint(
        0, 255, (n_chunks, 1, cfg.n_cameras, 3, *cfg.image_hw), dtype=torch.uint8, generator=g
    )
    proprio = torch.randn(n_chunks * cfg.image_every_steps, 1, cfg.proprio_dim, generator=g)
    noise = torch.randn(n_chunks, 1, cfg.chunk_size, cfg.action_dim, generator=g, device="cpu").to(device)

    def run(engine: InferenceEngine) -> torch.Tensor:
        engine.reset()
        out = []
        for step in range(n_chunks * cfg.image_every_steps):
            chunk, i = divmod(step, cfg.image_every_steps)
            a = engine.step(
                proprio[step],
                proprio[step] * 0.5,
                step / cfg.rate_hz,
                images=frames[chunk] if i == 0 else None,
                noise=noise[chunk] if i == 0 else None,
            )
            if a is not None:
                out.append(a.float().cpu())
        engine.reset()
        return torch.stack(out)

    ref = run(ref_engine)
    del ref_engine
    return {name: float((run(e) - ref).norm() / ref.norm()) for name, e in engines.items()}


def bench_inference(
    model: Policy,
    n_chunks: int,
    warmup_chunks: int = 2,
    engine: InferenceEngine | None = None,
    profile_path: str | Path | None = None,
) -> dict[str, Any]:
    """Latency of the engine at batch 1 over a 30 Hz stream: 7 plain ticks + 1 image tick per chunk."""
    cfg = model.cfg
    device = next(model.parameters()).device
    out: dict[str, Any] = {"device": _device_name(device)}
    if engine is None:
        engine, info = _engine(model)
        out.update(info)
    else:
        out.update(
            {
                "cuda_graphs": bool(engine._graphs),
                "compiled": engine.compile,
                "cast_weights": engine.cast_weights,
            }
        )
    images, proprio = _stream_inputs(cfg)
    A = cfg.action_dim
    prev = torch.zeros(1, A)
    tick_ms, chunk_ms = [], []
    step = 0
    engine.reset()
    for chunk in range(warmup_chunks + n_chunks):
        for i in range(cfg.image_every_steps):
            ts = step / cfg.rate_hz
            _sync(device)
            t0 = time.perf_counter()
            if i == 0:
                actions = engine.step(proprio, prev, ts, images=images).cpu()
            else:
                engine.observe(proprio, prev, ts)
                _sync(device)
            dt_ms = (time.perf_counter() - t0) * 1e3
            if chunk >= warmup_chunks:
                (chunk_ms if i == 0 else tick_ms).append(dt_ms)
            prev = actions[:, min(i, cfg.execute_steps - 1)]
            step += 1
    out["infer_tick_ms"] = _stats(tick_ms)
    out["infer_chunk_ms"] = _stats(chunk_ms)
    out["threads"] = torch.get_num_threads() if device.type == "cpu" else None
    if profile_path is not None:

        def two_chunks() -> None:
            nonlocal step
            for _ in range(2 * cfg.image_every_steps):
                image_tick = step % cfg.image_every_steps == 0
                engine.step(proprio, prev, step / cfg.rate_hz, images=images if image_tick else None)
                step += 1
            _sync(device)

        write_profile(two_chunks, profile_path, f"inference, 2 chunks (16 ticks), {out['device']}")
    return out


def write_profile(fn, path: str | Path, title: str, row_limit: int = 25) -> None:
    """Run fn() under torch.profiler; write the op table (by self device time) and the top kernels to path.
    A failure is written to the file instead of raised (profiling never costs the measurement)."""
    try:
        _write_profile(fn, path, title, row_limit)
    except Exception:
        Path(path).write_text(f"{title}\n\nprofiling failed:\n{traceback.format_exc()}")


def _write_profile(fn, path: str | Path, title: str, row_limit: int) -> None:
    from torch.profiler import ProfilerActivity, profile

    acts = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if torch.cuda.is_available() else [])
    with profile(activities=acts) as prof:
        fn()
    ev = prof.key_averages()
    key = (
        "self_device_time_total"
        if hasattr(next(iter(ev)), "self_device_time_total")
        else "self_cuda_time_total"
    )
    lines = [title, ""]
    try:
        lines.append(ev.table(sort_by=key, row_limit=row_limit, max_name_column_width=90))
    except Exception as e:  # pragma: no cover - profiler API differences
        lines.append(f"(table failed: {e})")
    kernels = [e for e in prof.events() if getattr(e, "device_type", None) == torch.autograd.DeviceType.CUDA]
    by_name: dict[str, list[float]] = {}
    for e in kernels:
        by_name.setdefault(e.name, []).append(e.device_time if hasattr(e, "device_time") else e.cuda_time)
    total = sum(sum(v) for v in by_name.values())
    lines += [
        "",
        f"device kernels: {len(kernels)} launches, {total / 1e3:.3f} ms in total; top {row_limit} by time:",
    ]
    for name, ts in sorted(by_name.items(), key=lambda kv: -sum(kv[1]))[:row_limit]:
        lines.append(f"{sum(ts) / 1e3:10.3f} ms {len(ts):6d} x  {name[:150]}")
    Path(path).write_text("\n".join(lines) + "\n")


class _StaticData:
    def __init__(self, batch: PolicyBatch) -> None:
        self._batch = batch

    def batch(self, step: int) -> PolicyBatch:
        return self._batch


def bench_training(
    cfg: PolicyConfig,
    device: torch.device,
    batch_size: int,
    iters: int,
    warmup: int,
    encoder_mode: str,
    compile_model: bool,
    compile_encoder: bool = False,
    compile_blocks: bool = False,
    profile_path: str | Path | None = None,
) -> dict[str, Any]:
    from spd_policy._train import TrainConfig, Trainer

    batch = SyntheticTask(cfg, batch_size, seed=0, device=device).batch(0)
    with tempfile.TemporaryDirectory() as run_dir:
        tcfg = TrainConfig(
            run_dir=run_dir,
            steps=10**9,
            batch_size=batch_size,
            quiet=True,
            resume=False,
            encoder_mode=encoder_mode,
            feature_pool_size=1,
            compile=compile_model,
            compile_encoder=compile_encoder,
            compile_blocks=compile_blocks,
            device=str(device),
            model=cfg,
        )
        trainer = Trainer(tcfg, _StaticData(batch))
        del batch
        t_first = time.perf_counter()
        times_ms = []
        for i in range(warmup + iters):
            _sync(device)
            t0 = time.perf_counter()
            loss = trainer.train_step()
            _sync(device)
            if i == 0:
                first_ms = (time.perf_counter() - t_first) * 1e3
            if i >= warmup:
                times_ms.append((time.perf_counter() - t0) * 1e3)
        if profile_path is not None:

            def one_step() -> None:
                trainer.train_step()
                _sync(device)

            write_profile(one_step, profile_path, f"training step, {_device_name(device)}, {encoder_mode}")
    flops = count_flops(cfg, batch_size)
    step_s = _stats(times_ms)["p50"] / 1e3
    peak = peak_flops(_device_name(device))
    model_flops = (
        flops["train_step_flops"]
        if encoder_mode == "online"
        else flops["train_step_flops"] - flops["encoder_forward_flops"]
    )
    out = {
        "encoder_mode": encoder_mode,
        "compile": compile_model,
        "compile_encoder": compile_encoder,
        "compile_blocks": compile_blocks,
        "attention": cfg.attention_backend,
        "batch_size": batch_size,
        "train_step_ms": _stats(times_ms),
        "first_step_ms": first_ms,
        "tokens_per_s": flops["tokens_per_window"] * batch_size / step_s,
        "images_per_s": cfg.n_image_steps * cfg.n_cameras * batch_size / step_s,
        "model_flops_per_step": model_flops,
        "achieved_tflops_per_s": model_flops / step_s / 1e12,
        "mfu": (model_flops / step_s / peak) if peak else None,
        "final_loss": loss,
    }
    if device.type == "cuda":
        out["max_memory_gib"] = torch.cuda.max_memory_allocated(device) / 2**30
        torch.cuda.reset_peak_memory_stats(device)
    return out


def _device_name(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    import platform

    return f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="spd-policy-bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--quiet", action="store_true", help="print nothing")
    p.add_argument(
        "--config",
        choices=tuple(CONFIGS),
        default="published",
        help="model configuration (PolicyConfig and its class methods)",
    )
    p.add_argument("--tiny", action="store_true", help="= --config tiny: a quick smoke run of every path")
    p.add_argument("--chunk-size", type=int, choices=(8, 32), default=None, help="ablation: chunk size c")
    p.add_argument("--window", type=int, choices=(1, 32), default=None, help="ablation: window w [steps]")
    p.add_argument(
        "--cpu-train",
        action="store_true",
        help="also time the training step on the CPU (online encoder, float32, SDPA), at --batch-size",
    )
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--train-iters", type=int, default=10)
    p.add_argument("--warmup", type=int, default=3)
    p.add_argument(
        "--variants",
        default="online,online+compile_encoder,cached",
        help="training variants, comma-separated: online or cached, each with optional +compile_encoder, "
        "+compile_blocks, +compile_model, +sdpa (dense-mask SDPA instead of FlexAttention)",
    )
    p.add_argument(
        "--engine-variants",
        default="default,graphs",
        help=f"GPU inference engines to time, comma-separated, from {sorted(ENGINE_VARIANTS)}; the first is "
        "the headline",
    )
    p.add_argument("--profile", default=None, metavar="DIR", help="write torch.profiler tables to DIR")
    p.add_argument("--infer-chunks", type=int, default=50, help="timed chunks on GPU (8 ticks each)")
    p.add_argument("--cpu-infer-chunks", type=int, default=5, help="timed chunks on CPU")
    p.add_argument("--no-train", action="store_true")
    p.add_argument("--no-cpu", action="store_true", help="skip CPU inference")
    p.add_argument("--cpu-threads", type=int, default=None)
    p.add_argument("--out", default=None, help="also write the JSON here, after every section")
    return p


def run(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the benchmark; returns one JSON-able dict (printed unless --quiet)."""
    args = build_parser().parse_args(list(argv or []))
    preset = "tiny" if args.tiny else args.config
    overrides = {
        k: v
        for k, v in (("chunk_size", args.chunk_size), ("attn_window_steps", args.window))
        if v is not None
    }

    def cfg_fn(**kw) -> PolicyConfig:
        return CONFIGS[preset](**{**overrides, **kw})

    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    has_cuda = torch.cuda.is_available()
    gpu = torch.device("cuda") if has_cuda else None
    cfg = cfg_fn()
    with torch.device("meta"):
        params = count_parameters(Policy(cfg))
    result: dict[str, Any] = {
        "device": _device_name(gpu) if gpu else _device_name(torch.device("cpu")),
        "torch": torch.__version__,
        "config": CONFIG_NOTES.get(preset, preset),
        "chunk_size": cfg.chunk_size,
        "attn_window_steps": cfg.attn_window_steps,
        "parameters": params,
        "peak_bf16_flops_per_s": peak_flops(_device_name(gpu)) if gpu else None,
        "flops": count_flops(cfg, args.batch_size),
        "errors": {},
    }

    def save() -> None:
        if args.out:
            Path(args.out).write_text(json.dumps(result, indent=2))

    result["infer"] = {}
    targets = ([gpu] if gpu else []) + ([] if args.no_cpu else [torch.device("cpu")])
    prof_dir = Path(args.profile) if args.profile else None
    if prof_dir:
        prof_dir.mkdir(parents=True, exist_ok=True)
    for dev in targets:
        say(f"[bench] inference on {dev} ...")
        try:
            with _threads(args.cpu_threads if dev.type == "cpu" else None):
                torch.manual_seed(0)
                with torch.device(dev):
                    model = Policy(cfg_fn()).eval()
                if dev.type == "cuda":
                    _bench_gpu_engines(model, args, result, say, prof_dir, save)
                else:
                    r = bench_inference(model, n_chunks=args.cpu_infer_chunks, warmup_chunks=1)
                    result["infer"]["cpu"] = r
                    say(
                        f"[bench]   tick p50 {r['infer_tick_ms']['p50']:.2f} ms, "
                        f"chunk p50 {r['infer_chunk_ms']['p50']:.2f} ms"
                    )
            del model
        except Exception as e:
            result["errors"][f"infer_{dev.type}"] = f"{type(e).__name__}: {e}"
            say(traceback.format_exc())
        save()
    if args.cpu_train and not args.no_train:
        say(f"[bench] training online on the CPU, batch {args.batch_size} ...")
        try:
            with _threads(args.cpu_threads):
                r = bench_training(
                    cfg_fn(),
                    torch.device("cpu"),
                    args.batch_size,
                    args.train_iters,
                    args.warmup,
                    "online",
                    False,
                )
            r["threads"] = torch.get_num_threads() if args.cpu_threads is None else args.cpu_threads
            result["train_cpu"] = r
            say(f"[bench]   {r['train_step_ms']['p50']:.0f} ms/step on the CPU")
        except Exception as e:
            result["errors"]["train_cpu"] = f"{type(e).__name__}: {e}"
            say(traceback.format_exc())
        save()
    if gpu and not args.no_train:
        result["train"] = {}
        for variant in [v for v in args.variants.split(",") if v]:
            mode = "cached" if variant.startswith("cached") else "online"
            compile_encoder = "compile_encoder" in variant
            compile_model = "compile_model" in variant
            compile_blocks = "compile_blocks" in variant
            say(f"[bench] training {variant} on {result['device']} ...")
            try:
                train_cfg = cfg_fn(attention_backend="sdpa" if "sdpa" in variant else "auto")
                r = bench_training(
                    train_cfg,
                    gpu,
                    args.batch_size,
                    args.train_iters,
                    args.warmup,
                    mode,
                    compile_model,
                    compile_encoder,
                    compile_blocks,
                    profile_path=prof_dir / f"profile_train_{variant.replace('+', '_')}.txt"
                    if prof_dir
                    else None,
                )
                r["dynamo"] = _dynamo_counters()
                result["train"][variant] = r
                say(f"[bench]   {r['train_step_ms']['p50']:.1f} ms/step, mfu {r['mfu']}")
            except Exception as e:
                result["errors"][f"train_{variant}"] = f"{type(e).__name__}: {e}"
                say(traceback.format_exc())
            torch.cuda.empty_cache()
            save()
        online = [v for v in result["train"] if v.startswith("online")]
        if online:  # the fastest online variant is the headline
            main = min((result["train"][v] for v in online), key=lambda r: r["train_step_ms"]["p50"])
            result["train_variant"] = (
                f"{main['encoder_mode']} (compile_encoder={main['compile_encoder']}, "
                f"compile_blocks={main['compile_blocks']}, attention={main['attention']})"
            )
            result.update({k: main[k] for k in ("train_step_ms", "tokens_per_s", "mfu")})
    first = result["infer"].get("cuda") or result["infer"].get("cpu")
    if first:
        result["infer_tick_ms"] = first["infer_tick_ms"]
        result["infer_chunk_ms"] = first["infer_chunk_ms"]
    save()
    if args.json and not args.quiet:
        print(json.dumps(result, indent=2))
    return result


def _bench_gpu_engines(
    model: Policy, args, result: dict, say, prof_dir: Path | None, save=lambda: None
) -> None:
    """Time each of --engine-variants on the GPU, check their actions against a float32 engine."""
    names = [v for v in args.engine_variants.split(",") if v]
    unknown = [n for n in names if n not in ENGINE_VARIANTS]
    if unknown:
        from spd_policy._errors import UnknownChoiceError

        raise UnknownChoiceError("engine variant", unknown[0], tuple(ENGINE_VARIANTS))
    engines, infos = {}, {}
    for name in names:
        say(f"[bench]   building engine {name} ...")
        engines[name], infos[name] = _engine(model, **ENGINE_VARIANTS[name])
    say("[bench]   checking the engines against a float32 engine ...")
    agreement = engine_agreement(model, engines)
    variants: dict[str, Any] = {}
    result["infer"]["cuda_variants"] = variants
    for i, name in enumerate(names):
        prof = prof_dir / "profile_infer.txt" if (prof_dir and i == 0) else None
        r = bench_inference(
            model, n_chunks=args.infer_chunks, warmup_chunks=2, engine=engines[name], profile_path=prof
        )
        r.update(infos[name])
        r["rel_error_vs_float32"] = agreement[name]
        variants[name] = r
        result["infer"].setdefault("cuda", r)
        save()
        say(
            f"[bench]   {name}: tick p50 {r['infer_tick_ms']['p50']:.3f} ms, chunk p50 "
            f"{r['infer_chunk_ms']['p50']:.3f} ms, rel. error vs float32 {agreement[name]:.2e}"
        )
    if "graphs" in variants and names[0] != "graphs":
        base, head = variants["graphs"], variants[names[0]]
        result["infer"]["speedup_vs_graphs"] = {
            k: base[k]["p50"] / head[k]["p50"] for k in ("infer_tick_ms", "infer_chunk_ms")
        }
    del engines


def _dynamo_counters() -> dict[str, Any]:
    try:
        from torch._dynamo.utils import counters
    except Exception:  # pragma: no cover
        return {}
    out = {k: dict(counters[k]) for k in ("stats", "graph_break", "recompiles") if k in counters}
    out["graph_break"] = {k[:200]: v for k, v in list(out.get("graph_break", {}).items())[:10]}
    counters.clear()
    return out


@contextlib.contextmanager
def _threads(n: int | None):
    if n is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _cli() -> None:
    run(sys.argv[1:])


if __name__ == "__main__":
    _cli()
