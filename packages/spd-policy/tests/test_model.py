import dataclasses

import pytest
import torch

from spd_policy._model import Policy, PolicyConfig, TokenMeta, count_parameters, dense_mask
from spd_policy._synthetic import SyntheticTask

from .conftest import make_policy


def _velocity(model, batch, x_t, t, backend="sdpa"):
    with torch.no_grad():
        return model.velocity(model.embed_observations(batch), x_t, t, backend)


def _chunk_inputs(cfg, B, seed=0):
    g = torch.Generator().manual_seed(seed)
    x_t = torch.randn(B, cfg.n_image_steps, cfg.chunk_size, cfg.action_dim, generator=g)
    return x_t, torch.rand(B, cfg.n_image_steps, generator=g)


def test_published_configuration_matches_published_parameter_counts():
    with torch.device("meta"):
        counts = count_parameters(Policy(PolicyConfig()))
    assert counts["total"] == pytest.approx(222e6, rel=0.03)
    assert counts["vision_encoder"] == pytest.approx(86e6, rel=0.03)
    assert counts["action_expert"] == pytest.approx(58e6, rel=0.03)


def test_published_layout_has_1152_tokens_per_window():
    cfg = PolicyConfig()
    n_obs = cfg.seq_steps * 2 + cfg.n_image_steps * cfg.image_tokens_per_step
    assert n_obs + cfg.n_image_steps * cfg.chunk_size == 1152
    assert cfg.xattn_after == (1, 3, 5)


def test_a_future_token_never_changes_a_past_output(tiny_model, tiny_batch):
    cfg = tiny_model.cfg
    x_t, t = _chunk_inputs(cfg, 2)
    ref = _velocity(tiny_model, tiny_batch, x_t, t)
    cut = 16  # perturb everything at steps >= 16 (chunks 2 and 3 and their images)
    b = dataclasses.replace(tiny_batch)
    b.proprio = b.proprio.clone()
    b.proprio[:, cut:] += 5.0
    b.prev_action = b.prev_action.clone()
    b.prev_action[:, cut:] -= 5.0
    b.images = b.images.clone()
    b.images[:, cut // 8 :] = 255 - b.images[:, cut // 8 :]
    x2 = x_t.clone()
    x2[:, cut // 8 :] += 3.0
    out = _velocity(tiny_model, b, x2, t)
    past = cut // 8
    torch.testing.assert_close(out[:, :past], ref[:, :past], rtol=0, atol=1e-6)
    assert (out[:, past:] - ref[:, past:]).abs().max() > 1e-3


def test_chunks_do_not_see_each_other(tiny_model, tiny_batch):
    x_t, t = _chunk_inputs(tiny_model.cfg, 2)
    ref = _velocity(tiny_model, tiny_batch, x_t, t)
    x2, t2 = x_t.clone(), t.clone()
    x2[:, 1] += 1.0
    t2[:, 1] = 0.9
    out = _velocity(tiny_model, tiny_batch, x2, t2)
    keep = [0, 2, 3]
    torch.testing.assert_close(out[:, keep], ref[:, keep], rtol=0, atol=1e-6)


def test_mask_equals_its_definition_on_jittered_timestamps():
    cfg = PolicyConfig.tiny(attn_window_steps=5)
    model = make_policy(cfg)
    batch = SyntheticTask(cfg, 2, seed=3).batch(0)
    g = torch.Generator().manual_seed(0)
    batch.timestamps_s = batch.timestamps_s + 0.2 / cfg.rate_hz * torch.rand(
        batch.timestamps_s.shape, generator=g
    )
    batch.valid[1, -3:] = False
    meta = model.token_meta(model.embed_observations(batch))
    mask = dense_mask(meta, meta.pos_steps.shape[1])[:, 0]
    pos, is_obs, group, valid = meta.pos_steps, meta.is_obs, meta.group, meta.valid
    step = torch.round(pos).long()  # timestamps -> step grid
    for b in range(2):
        for q in range(0, pos.shape[1], 7):
            for k in range(pos.shape[1]):
                if q == k:
                    want = True
                elif is_obs[k]:
                    want = bool(valid[b, k]) and 0 <= int(step[b, q] - step[b, k]) < 5
                else:
                    want = bool(valid[b, k]) and not is_obs[q] and int(group[q]) == int(group[k])
                assert bool(mask[b, q, k]) == want, (b, q, k)


@pytest.mark.parametrize("window", [1, 5])
def test_sliding_window_is_exact_for_one_attention_layer(window):
    cfg = PolicyConfig.tiny(n_layer=1, attn_window_steps=window)
    model = make_policy(cfg)
    batch = SyntheticTask(cfg, 1, seed=2).batch(0)
    x_t, t = _chunk_inputs(cfg, 1)
    ref = _velocity(model, batch, x_t, t)
    chunk = 3  # at step 24
    inside, outside = 24 - window + 1, 24 - window
    for step, should_change in ((inside, True), (outside, False)):
        b = dataclasses.replace(batch, proprio=batch.proprio.clone())
        b.proprio[:, step] += 3.0
        diff = (_velocity(model, b, x_t, t)[:, chunk] - ref[:, chunk]).abs().max()
        assert (diff > 1e-4) == should_change, (step, float(diff))


@pytest.mark.filterwarnings("ignore:flex_attention called without torch.compile")
def test_flex_attention_and_masked_sdpa_agree_on_cpu(tiny_model, tiny_batch):
    x_t, t = _chunk_inputs(tiny_model.cfg, 2)
    a = _velocity(tiny_model, tiny_batch, x_t, t, backend="sdpa")
    b = _velocity(tiny_model, tiny_batch, x_t, t, backend="flex")
    torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_compiled_flex_attention_and_masked_sdpa_agree_on_gpu():
    cfg = PolicyConfig.tiny(d_model=64, n_head=2)
    model = make_policy(cfg).cuda()
    batch = SyntheticTask(cfg, 2, seed=1, device="cuda").batch(0)
    x_t, t = (x.cuda() for x in _chunk_inputs(cfg, 2))
    a = _velocity(model, batch, x_t, t, backend="sdpa")
    b = _velocity(model, batch, x_t, t, backend="flex")
    torch.testing.assert_close(a, b, rtol=1e-3, atol=1e-3)
    # and the backward runs through the compiled flex kernel
    model.train()
    model.loss(batch, backend="flex")["loss"].backward()


def test_every_trainable_parameter_gets_a_gradient(tiny_cfg, tiny_batch):
    model = make_policy(tiny_cfg).train()
    model.loss(tiny_batch)["loss"].backward()
    missing = [n for n, p in model.named_parameters() if p.requires_grad and p.grad is None]
    assert missing == []
    assert all(p.grad is None for p in model.encoder.parameters())


@pytest.mark.parametrize(("window", "chunk"), [(1, 8), (32, 32), (1, 32)])
def test_ablation_switches_run(window, chunk):
    cfg = PolicyConfig.tiny(attn_window_steps=window, chunk_size=chunk)
    model = make_policy(cfg).train()
    batch = SyntheticTask(cfg, 2).batch(0)
    out = model.loss(batch)
    out["loss"].backward()
    assert torch.isfinite(out["loss"])
    # chunks of 32 run past the 32-step window: only in-window targets count
    assert int(out["n_targets"]) == 2 * sum(min(chunk, 32 - 8 * s) for s in range(4))


def test_cached_features_give_the_same_loss_as_online_encoding(tiny_model, tiny_batch):
    feats = tiny_model.encode_images(tiny_batch.images)
    cached = dataclasses.replace(tiny_batch, images=None, image_features=feats)
    torch.manual_seed(0)
    a = tiny_model.loss(tiny_batch)["loss"]
    torch.manual_seed(0)
    b = tiny_model.loss(cached)["loss"]
    torch.testing.assert_close(a, b)


def test_token_meta_marks_observation_and_chunk_tokens(tiny_model, tiny_batch):
    meta: TokenMeta = tiny_model.token_meta(tiny_model.embed_observations(tiny_batch))
    cfg = tiny_model.cfg
    n_obs = cfg.seq_steps * 2 + cfg.n_image_steps * cfg.image_tokens_per_step
    assert int(meta.is_obs.sum()) == n_obs
    assert (meta.group[:n_obs] == -1).all() and (meta.group[n_obs:] >= 0).all()


def test_compiled_regions_trace_without_graph_breaks_and_change_nothing(tiny_cfg, tiny_batch):
    """Regional compilation through dynamo (backend "eager": the traced graphs run as traced): the loss and
    every gradient equal the eager model's; identical blocks share their compiled code."""
    from torch._dynamo.utils import counters

    from spd_policy._model import compile_regions, strip_compiled

    ref_model, model = make_policy(tiny_cfg).train(), make_policy(tiny_cfg).train()
    counters.clear()
    names = compile_regions(model, backend="eager")
    assert "blocks.0" in names and "pool" in names and "xattn.0.0" in names and "encoder.blocks.0" in names
    torch.manual_seed(0)
    ref = ref_model.loss(tiny_batch)["loss"]
    ref.backward()
    torch.manual_seed(0)
    out = model.loss(tiny_batch)["loss"]
    out.backward()
    torch.testing.assert_close(out, ref, rtol=1e-6, atol=1e-6)
    grads = dict(ref_model.named_parameters())
    for n, p in model.named_parameters():
        if p.grad is not None:
            torch.testing.assert_close(p.grad, grads[n].grad, rtol=1e-5, atol=1e-6, msg=n)
    assert dict(counters["graph_break"]) == {}
    # 4 trunk blocks (3 + the last), pooling + perceiver shapes, 2 encoder blocks: a few graphs, not one each
    assert counters["stats"]["unique_graphs"] <= 6
    strip_compiled(model)
    assert all(m._compiled_call_impl is None for m in model.modules())


def test_config_numbers_that_do_not_fit_raise_invalid_config_error_naming_the_fields():
    from spd_policy._errors import InvalidConfigError, SpdPolicyError

    base = PolicyConfig.tiny()
    PolicyConfig.tiny(execute_steps=base.chunk_size)  # at the bound: fine
    with pytest.raises(InvalidConfigError, match="execute_steps") as info:
        PolicyConfig.tiny(execute_steps=base.chunk_size + 1)
    assert isinstance(info.value, SpdPolicyError) and isinstance(info.value, ValueError)
    with pytest.raises(InvalidConfigError, match="seq_steps"):
        PolicyConfig.tiny(seq_steps=base.seq_steps + 1)
    with pytest.raises(InvalidConfigError, match="n_head"):
        PolicyConfig.tiny(d_model=base.d_model + 1)
