import pytest
import torch

from spd_policy._inference import InferenceEngine
from spd_policy._model import PolicyConfig
from spd_policy._synthetic import SyntheticTask

from .conftest import make_policy, replay_through_engine

# float32 on CPU; the engine sums attention over cache slots in another order than the full pass
_TOLERANCE = 1e-4


def _run_engine(engine, batch, noise):
    cfg = engine.cfg
    out = []
    for t in range(cfg.seq_steps):
        image_tick = t % cfg.image_every_steps == 0
        s = t // cfg.image_every_steps
        a = engine.step(
            batch.proprio[:, t],
            batch.prev_action[:, t],
            float(batch.timestamps_s[0, t]),
            images=batch.images[:, s] if image_tick else None,
            noise=noise[:, s] if image_tick else None,
        )
        assert (a is not None) == image_tick
        if a is not None:
            out.append(a)
    return torch.stack(out, dim=1)  # (B, S, execute_steps, A)


@pytest.mark.parametrize(
    ("window", "chunk"),
    [(16, 8), (1, 8), (32, 32), (5, 32)],
)
def test_incremental_engine_matches_the_full_forward_pass(window, chunk):
    cfg = PolicyConfig.tiny(attn_window_steps=window, chunk_size=chunk)
    model = make_policy(cfg)
    batch = SyntheticTask(cfg, 2, seed=4).batch(0)
    batch.timestamps_s = batch.timestamps_s[:1].expand(2, -1).contiguous()  # one clock for the engine
    noise = torch.randn(
        2, cfg.n_image_steps, cfg.chunk_size, cfg.action_dim, generator=torch.Generator().manual_seed(0)
    )
    full = model.sample_actions(batch, noise)[:, :, : cfg.execute_steps]
    engine = InferenceEngine(model, batch_size=2)
    inc = _run_engine(engine, batch, noise)
    torch.testing.assert_close(inc, full, rtol=_TOLERANCE, atol=_TOLERANCE)
    assert full.abs().mean() > 0.1  # not trivially zero


def test_cache_holds_exactly_one_window_of_tokens():
    engine = InferenceEngine(make_policy(PolicyConfig.tiny(attn_window_steps=16)))
    assert engine.capacity == 2 * 16 + 2 * 12  # 16 steps x 2 tokens + 2 image steps x 12 tokens


def test_reset_forgets_the_history(tiny_cfg):
    model = make_policy(tiny_cfg)
    batch = SyntheticTask(tiny_cfg, 1, seed=5).batch(0)
    noise = torch.randn(1, tiny_cfg.n_image_steps, tiny_cfg.chunk_size, tiny_cfg.action_dim)
    engine = InferenceEngine(model)
    first = _run_engine(engine, batch, noise)
    engine.reset()
    again = _run_engine(engine, batch, noise)
    torch.testing.assert_close(first, again, rtol=0, atol=0)


def test_engine_runs_with_sampled_noise(tiny_model):
    cfg = tiny_model.cfg
    engine = InferenceEngine(tiny_model)
    batch = SyntheticTask(cfg, 1).batch(0)
    a = engine.step(batch.proprio[:, 0], batch.prev_action[:, 0], 0.0, images=batch.images[:, 0])
    assert a.shape == (1, cfg.execute_steps, cfg.action_dim) and torch.isfinite(a).all()


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_graph_engine_matches_the_full_forward_pass_on_gpu(monkeypatch):
    monkeypatch.setattr(torch.backends.cudnn, "allow_tf32", False)  # the patch-embedding conv in float32
    monkeypatch.setattr(torch.backends.cuda.matmul, "allow_tf32", False)
    cfg = PolicyConfig.tiny()
    model = make_policy(cfg).cuda()
    batch = SyntheticTask(cfg, 1, seed=4, device="cuda").batch(0)
    noise = torch.randn(1, cfg.n_image_steps, cfg.chunk_size, cfg.action_dim, device="cuda")
    full = model.sample_actions(batch, noise, backend="sdpa")[:, :, : cfg.execute_steps]
    engine = InferenceEngine(model, autocast_dtype=None)  # float32 (tf32 off by default) with CUDA graphs
    assert engine._graphs
    inc = _run_engine(engine, batch, noise)
    torch.testing.assert_close(inc, full, rtol=1e-3, atol=1e-3)


def test_ticks_faster_than_the_grid_are_refused(tiny_model):
    from spd_policy._errors import SpdPolicyError

    engine = InferenceEngine(tiny_model)
    p = torch.zeros(1, tiny_model.cfg.proprio_dim)
    engine.observe(p, p, 10.0)
    with pytest.raises(SpdPolicyError, match="half a step"):
        engine.observe(p, p, 10.0 + 0.2 / 30)
    engine.observe(p, p, 10.0 + 1 / 30)  # the next grid tick is fine


def _stream(cfg, seed=4):
    batch = SyntheticTask(cfg, 1, seed=seed).batch(0)
    noise = torch.randn(
        1, cfg.n_image_steps, cfg.chunk_size, cfg.action_dim, generator=torch.Generator().manual_seed(0)
    )
    return batch, noise


def _rel_error(a, ref):
    return float((a.float() - ref.float()).norm() / ref.float().norm())


def test_bf16_engine_matches_the_float32_full_forward_within_bf16_rounding():
    cfg = PolicyConfig.tiny()
    model = make_policy(cfg)
    batch, noise = _stream(cfg)
    full = model.sample_actions(batch, noise)[:, :, : cfg.execute_steps]  # float32
    engine = InferenceEngine(model, autocast_dtype=torch.bfloat16)  # CPU autocast, weights cast once
    assert engine.cast_weights and engine.model is not model
    err = _rel_error(_run_engine(engine, batch, noise), full)
    assert err < 3e-2  # bf16 keeps 8 bits of mantissa: ~4e-3 per rounding
    assert err > 1e-6  # it did run in bf16


def test_casting_the_weights_once_gives_what_autocast_computes_in_every_call():
    cfg = PolicyConfig.tiny()
    model = make_policy(cfg)
    batch, noise = _stream(cfg)
    per_call = InferenceEngine(model, autocast_dtype=torch.bfloat16, cast_weights=False)
    once = InferenceEngine(model, autocast_dtype=torch.bfloat16, cast_weights=True)
    assert per_call.model is model and once.model is not model
    assert once.model.blocks[0].act.qkv.weight.dtype == torch.bfloat16
    assert once.model.blocks[0].act.norm1.weight.dtype == torch.float32  # norms stay float32
    assert once.model.flow_embed.fourier_freqs.dtype == torch.float32  # and buffers
    torch.testing.assert_close(
        _run_engine(once, batch, noise), _run_engine(per_call, batch, noise), rtol=0, atol=0
    )


def test_the_engine_copy_leaves_the_callers_model_alone_and_refresh_weights_follows_it():
    cfg = PolicyConfig.tiny()
    model = make_policy(cfg)
    batch, noise = _stream(cfg)
    engine = InferenceEngine(model, autocast_dtype=torch.bfloat16)
    assert all(p.dtype == torch.float32 for p in model.parameters())
    before = _run_engine(engine, batch, noise)
    with torch.no_grad():
        model.action_out.weight.mul_(-1.0)
    engine.reset()
    torch.testing.assert_close(_run_engine(engine, batch, noise), before, rtol=0, atol=0)  # a snapshot
    engine.refresh_weights()
    engine.reset()
    fresh = InferenceEngine(model, autocast_dtype=torch.bfloat16)
    torch.testing.assert_close(
        _run_engine(engine, batch, noise), _run_engine(fresh, batch, noise), rtol=0, atol=0
    )


def test_cast_weights_without_an_autocast_dtype_is_refused(tiny_model):
    with pytest.raises(ValueError, match="autocast_dtype"):
        InferenceEngine(tiny_model, autocast_dtype=None, cast_weights=True)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_compiled_cuda_engine_bf16_graphs_matches_the_float32_full_forward(monkeypatch):
    monkeypatch.setattr(torch.backends.cuda.matmul, "allow_tf32", False)
    cfg = PolicyConfig.tiny()
    model = make_policy(cfg).cuda()
    batch = SyntheticTask(cfg, 1, seed=4, device="cuda").batch(0)
    noise = torch.randn(1, cfg.n_image_steps, cfg.chunk_size, cfg.action_dim, device="cuda")
    full = model.sample_actions(batch, noise, backend="sdpa")[:, :, : cfg.execute_steps]
    engine = InferenceEngine(model, compile=True)  # bf16 weight copy, compiled regions, CUDA graphs
    assert engine.compile and engine.compile_error is None and engine._graphs and engine.cast_weights
    inc = _run_engine(engine, batch, noise)
    assert _rel_error(inc, full) < 3e-2
    eager = InferenceEngine(model, compile=False)  # the same bf16 numerics without compiled regions
    assert _rel_error(inc, _run_engine(eager, batch, noise)) < 1e-2


def test_execute_steps_a_multiple_of_the_image_period_runs_whole_chunks_open_loop():
    """c = 32 with execute_steps 16: a chunk is denoised on every 2nd image tick and its first 16 actions
    returned (equal to the full forward's chunks 0 and 2); the image ticks between only observe."""
    cfg = PolicyConfig.tiny(chunk_size=32, execute_steps=16, attn_window_steps=32)
    model = make_policy(cfg)
    batch = SyntheticTask(cfg, 1, seed=3).batch(0)
    noise = torch.randn(1, cfg.n_image_steps, 32, cfg.action_dim, generator=torch.Generator().manual_seed(0))
    full = model.sample_actions(batch, noise)
    engine = InferenceEngine(model)
    assert engine.act_every_image_ticks == 2
    acted = replay_through_engine(engine, batch, noise)
    assert sorted(acted) == [0, 16]
    for t, a in acted.items():
        torch.testing.assert_close(a, full[:, t // 8, :16], rtol=_TOLERANCE, atol=_TOLERANCE)
    engine.reset()  # a new episode acts on its first image tick again
    assert (
        engine.step(batch.proprio[:, 0], batch.prev_action[:, 0], 0.0, images=batch.images[:, 0]) is not None
    )


def test_execute_steps_between_image_periods_are_refused():
    from spd_policy._errors import InvalidConfigError

    PolicyConfig.tiny(chunk_size=32, execute_steps=16)  # a multiple of the 8-step period: fine
    PolicyConfig.tiny(chunk_size=32, execute_steps=7)  # within one period: fine (the queue holds the last)
    with pytest.raises(InvalidConfigError, match="image_every_steps"):
        PolicyConfig.tiny(chunk_size=32, execute_steps=12)
