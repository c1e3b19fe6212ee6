import importlib.util

import pytest
import torch
import torch.nn.functional as F
from safetensors.torch import save_file

from spd_policy._errors import WeightLoadingError
from spd_policy._vision import DinoVisionTransformer, VisionConfig, build_encoder, load_dinov3_weights


def _tiny() -> VisionConfig:
    return VisionConfig(patch_size=8, embed_dim=32, depth=2, n_heads=2, crop_hw=(16, 32), layerscale_init=0.5)


def _randomised(cfg: VisionConfig, seed: int = 0) -> DinoVisionTransformer:
    torch.manual_seed(seed)
    enc = DinoVisionTransformer(cfg)
    with torch.no_grad():
        for p in enc.parameters():
            p.add_(0.05 * torch.randn_like(p))
        for blk in enc.blocks:  # DINOv3 checkpoints have a zero key bias
            d = cfg.embed_dim
            blk.attn.qkv.bias[d : 2 * d] = 0
    return enc.eval()


def _as_timm(sd: dict) -> dict:
    out = {}
    for k, v in sd.items():
        if k == "rope_embed.periods":
            continue
        if k.endswith("attn.qkv.bias"):
            q, _, vb = v.chunk(3)
            out[k.replace("qkv.bias", "q_bias")] = q
            out[k.replace("qkv.bias", "v_bias")] = vb
            continue
        k = (
            k.replace("storage_tokens", "reg_token")
            .replace("ls1.gamma", "gamma_1")
            .replace("ls2.gamma", "gamma_2")
        )
        out[k] = v
    return out


def _as_hf(sd: dict, depth: int) -> dict:
    out = {
        "embeddings.cls_token": sd["cls_token"],
        "embeddings.register_tokens": sd["storage_tokens"],
        "embeddings.mask_token": sd["mask_token"].reshape(1, 1, -1),
        "embeddings.patch_embeddings.weight": sd["patch_embed.proj.weight"],
        "embeddings.patch_embeddings.bias": sd["patch_embed.proj.bias"],
        "norm.weight": sd["norm.weight"],
        "norm.bias": sd["norm.bias"],
    }
    for i in range(depth):
        b, h = f"blocks.{i}.", f"layer.{i}."
        q, k, v = sd[b + "attn.qkv.weight"].chunk(3)
        qb, _, vb = sd[b + "attn.qkv.bias"].chunk(3)
        out |= {
            h + "attention.q_proj.weight": q,
            h + "attention.k_proj.weight": k,
            h + "attention.v_proj.weight": v,
            h + "attention.q_proj.bias": qb,
            h + "attention.v_proj.bias": vb,
            h + "attention.o_proj.weight": sd[b + "attn.proj.weight"],
            h + "attention.o_proj.bias": sd[b + "attn.proj.bias"],
            h + "layer_scale1.lambda1": sd[b + "ls1.gamma"],
            h + "layer_scale2.lambda1": sd[b + "ls2.gamma"],
            h + "mlp.up_proj.weight": sd[b + "mlp.fc1.weight"],
            h + "mlp.up_proj.bias": sd[b + "mlp.fc1.bias"],
            h + "mlp.down_proj.weight": sd[b + "mlp.fc2.weight"],
            h + "mlp.down_proj.bias": sd[b + "mlp.fc2.bias"],
        }
        for n in ("norm1", "norm2"):
            out[h + f"{n}.weight"] = sd[b + f"{n}.weight"]
            out[h + f"{n}.bias"] = sd[b + f"{n}.bias"]
    return {"model." + k: v for k, v in out.items()}  # a wrapper prefix is stripped too


@pytest.mark.parametrize("naming", ["meta", "timm", "hf"])
def test_checkpoints_in_meta_timm_and_hf_naming_load_to_the_same_encoder(tmp_path, naming):
    cfg = _tiny()
    src = _randomised(cfg)
    sd = {k: v.contiguous() for k, v in src.state_dict().items()}
    sd = {"meta": lambda s: s, "timm": _as_timm, "hf": lambda s: _as_hf(s, cfg.depth)}[naming](sd)
    path = tmp_path / "dinov3.safetensors"
    save_file(sd, str(path))
    dst = build_encoder(VisionConfig(**{**cfg.__dict__, "checkpoint_path": str(path)}))
    x = torch.randn(2, 3, 16, 32)
    torch.testing.assert_close(dst(x), src(x), rtol=0, atol=0)
    assert not any(p.requires_grad for p in dst.parameters())


def test_meta_pth_checkpoint_with_bias_mask_loads(tmp_path):
    cfg = _tiny()
    src = _randomised(cfg)
    sd = dict(src.state_dict())
    d = cfg.embed_dim
    for i in range(cfg.depth):
        mask = torch.ones(3 * d)
        mask[d : 2 * d] = 0
        sd[f"blocks.{i}.attn.qkv.bias_mask"] = mask
    path = tmp_path / "dinov3.pth"
    torch.save(sd, path)
    dst = DinoVisionTransformer(cfg)
    load_dinov3_weights(dst, path)
    x = torch.randn(1, 3, 16, 32)
    torch.testing.assert_close(dst.eval()(x), src(x), rtol=0, atol=0)


def test_a_mismatched_checkpoint_names_the_missing_keys(tmp_path):
    cfg = _tiny()
    sd = dict(_randomised(cfg).state_dict())
    del sd["norm.weight"]
    path = tmp_path / "bad.safetensors"
    save_file({k: v.contiguous() for k, v in sd.items()}, str(path))
    with pytest.raises(WeightLoadingError, match=r"norm\.weight"):
        load_dinov3_weights(DinoVisionTransformer(cfg), path)


def test_published_encoder_is_vit_b16_with_140_patches_per_frame():
    cfg = VisionConfig()
    assert cfg.grid_hw == (10, 14) and cfg.n_patches == 140
    with torch.device("meta"):
        enc = DinoVisionTransformer(cfg)
    assert sum(p.numel() for p in enc.parameters()) == pytest.approx(86e6, rel=0.01)


def test_encoder_output_is_one_feature_per_patch():
    cfg = _tiny()
    enc = _randomised(cfg)
    pixels = enc.preprocess(torch.randint(0, 255, (3, 3, 24, 32), dtype=torch.uint8))
    assert pixels.shape == (3, 3, 16, 32)
    assert enc(pixels).shape == (3, cfg.n_patches, cfg.embed_dim)


@pytest.mark.skipif(importlib.util.find_spec("timm") is not None, reason="timm is installed")
def test_timm_provider_without_timm_says_how_to_install_it():
    with pytest.raises(ImportError, match=r"spd-policy\[timm\]"):
        build_encoder(VisionConfig(provider="timm"))


def test_patch_embedding_is_the_strided_convolution():
    from spd_policy._vision import PatchEmbed

    torch.manual_seed(0)
    pe = PatchEmbed(8, 32)
    x = torch.randn(3, 3, 20, 33)  # not multiples of the patch: the remainder is dropped, as by the conv
    ref = pe.proj(x).flatten(2).transpose(1, 2)
    out = pe(x)
    assert out.shape == (3, 2 * 4, 32)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)


def test_preprocess_crops_and_normalises_and_returns_the_asked_dtype():
    cfg = _tiny()
    enc = _randomised(cfg)
    u8 = torch.randint(0, 256, (2, 3, 24, 32), dtype=torch.uint8)
    x = u8[..., 4:20, :].float() / 255.0
    ref = (x - enc.pixel_mean) / enc.pixel_std
    torch.testing.assert_close(enc.preprocess(u8), ref, rtol=1e-6, atol=1e-6)
    assert enc.preprocess(u8, torch.bfloat16).dtype == torch.bfloat16


def test_rope_leaves_the_class_and_register_tokens_unrotated():
    """The rotation runs over all tokens with sin 0, cos 1 on the prefix: the same as rotating only patches."""
    from spd_policy._vision import _rotate_half

    cfg = _tiny()
    enc = _randomised(cfg)
    attn = enc.blocks[0].attn
    h, w = cfg.grid_hw
    n_prefix = 1 + cfg.n_registers
    x = torch.randn(2, n_prefix + h * w, cfg.embed_dim)
    sin, cos = enc.rope_embed(h, w)
    padded = (F.pad(sin, (0, 0, n_prefix, 0), value=0.0), F.pad(cos, (0, 0, n_prefix, 0), value=1.0))
    out = attn(x, padded)
    # reference: rotate the patch tokens only
    B, N, C = x.shape
    q, k, v = attn.qkv(x).view(B, N, 3, attn.n_heads, C // attn.n_heads).permute(2, 0, 3, 1, 4).unbind(0)

    def rot(t):
        p = t[:, :, n_prefix:]
        return torch.cat((t[:, :, :n_prefix], p * cos + _rotate_half(p) * sin), dim=2)

    y = F.scaled_dot_product_attention(rot(q), rot(k), v)
    ref = attn.proj(y.transpose(1, 2).reshape(B, N, C))
    torch.testing.assert_close(out, ref, rtol=1e-6, atol=1e-6)


def test_a_policy_trains_on_stand_in_dinov3_weights_from_a_user_path_and_keeps_them_frozen(tmp_path):
    """The published path with a small stand-in: weights from `VisionConfig.checkpoint_path` (the user's
    file; `--vision-checkpoint`), unchanged by training, left out of the policy checkpoint and read from
    the path again when the checkpoint is loaded."""
    from safetensors.torch import load_file

    from spd_policy._checkpoint import latest_checkpoint, load_policy
    from spd_policy._model import PolicyConfig
    from spd_policy._train import TrainConfig, Trainer

    cfg = _tiny()
    src = _randomised(cfg, seed=3)
    path = tmp_path / "dinov3_stand_in.safetensors"
    save_file({k: v.contiguous() for k, v in src.state_dict().items()}, str(path))
    vision = VisionConfig(**{**cfg.__dict__, "checkpoint_path": str(path)})
    run = tmp_path / "run"
    trainer = Trainer(
        TrainConfig(
            run_dir=str(run), steps=2, batch_size=2, quiet=True, model=PolicyConfig.tiny(vision=vision)
        )
    )
    trainer.run()
    expected = src.state_dict()
    for n, v in trainer.model.encoder.state_dict().items():
        assert torch.equal(v, expected[n]), n
    saved = load_file(str(latest_checkpoint(run) / "model.safetensors"))
    assert saved and not any(k.startswith("encoder.") for k in saved)
    for n, v in load_policy(run).encoder.state_dict().items():
        assert torch.equal(v, expected[n]), n
