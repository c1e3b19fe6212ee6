"""The trainable conv encoder (`VisionConfig(provider="conv")`): it is trained, saved and run with the
policy, while the DINOv3 providers stay frozen; and the experiment configuration with its w/c ablation."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from spd_policy._checkpoint import latest_checkpoint, load_model_weights, load_policy
from spd_policy._conv_encoder import ConvEncoder, group_count
from spd_policy._errors import CheckpointError, InvalidConfigError, SpdPolicyError
from spd_policy._inference import InferenceEngine
from spd_policy._model import Policy, PolicyConfig, count_parameters
from spd_policy._normalization import Normalization
from spd_policy._optim import split_parameters
from spd_policy._runtime import PolicyRuntime
from spd_policy._synthetic import SyntheticTask
from spd_policy._train import TrainConfig, Trainer
from spd_policy._vision import VisionConfig, build_encoder

from .conftest import make_policy, replay_through_engine

_TINY_CONV = VisionConfig(
    provider="conv", patch_size=8, embed_dim=32, crop_hw=(16, 32), conv_channels=(8,), conv_strides=(2,)
)


def _tiny_conv_cfg(**kw) -> PolicyConfig:
    return PolicyConfig.tiny(vision=_TINY_CONV, **kw)


def _train_cfg(tmp_path, model: PolicyConfig, steps: int = 1, **kw) -> TrainConfig:
    return TrainConfig(
        run_dir=str(tmp_path),
        steps=steps,
        batch_size=2,
        quiet=True,
        log_every=1,
        ckpt_every=10**9,
        ema_half_life_steps=1.0,
        model=model,
        **kw,
    )


def _encoder_weights(model: Policy) -> dict[str, torch.Tensor]:
    return {n: p.detach().clone() for n, p in model.encoder.named_parameters()}


# --- the encoder itself


def test_conv_encoder_gives_one_token_per_patch_of_the_grid_row_major():
    cfg = VisionConfig(provider="conv", patch_size=28, embed_dim=64, crop_hw=(168, 224))
    enc = build_encoder(cfg)
    assert isinstance(enc, ConvEncoder) and cfg.grid_hw == (6, 8) and cfg.n_patches == 48
    pixels = enc.preprocess(torch.randint(0, 256, (2, 3, 168, 224), dtype=torch.uint8))
    tokens = enc(pixels)
    assert tokens.shape == (2, 48, 64)
    # row-major over the grid, and local: pixels inside patch (row 1, column 2) reach that token and its
    # 3 x 3 neighbourhood on the grid (the grid-level 3x3 conv), no token further away. (The GroupNorms,
    # whose statistics span the whole frame, are taken out to see the convolutions' footprint.)
    for i, m in enumerate(enc.stem):
        if isinstance(m, torch.nn.GroupNorm):
            enc.stem[i] = torch.nn.Identity()
    tokens = enc(pixels)
    bumped = pixels.clone()
    bumped[:, :, 28 + 10 : 28 + 18, 56 + 10 : 56 + 18] += 3.0
    change = (enc(bumped) - tokens).abs().sum(-1)[0].view(6, 8)
    rows, cols = torch.meshgrid(torch.arange(6), torch.arange(8), indexing="ij")
    near = ((rows - 1).abs() <= 1) & ((cols - 2).abs() <= 1)
    assert change[1, 2] > 0 and (change[~near] == 0).all()


def test_conv_encoder_parameters_are_trainable_and_dinov3_is_frozen():
    conv = build_encoder(_TINY_CONV)
    assert conv.trainable and all(p.requires_grad for p in conv.parameters())
    dino = build_encoder(dataclasses.replace(_TINY_CONV, provider="native", depth=1, n_heads=2))
    assert not getattr(dino, "trainable", False) and not any(p.requires_grad for p in dino.parameters())


def test_group_count_is_the_largest_divisor_up_to_the_limit():
    assert [group_count(c, 8) for c in (16, 12, 7, 3, 64)] == [8, 6, 7, 3, 8]


def test_conv_config_numbers_that_do_not_fit_are_refused_naming_the_fields():
    VisionConfig(provider="conv", patch_size=8, crop_hw=(16, 32), conv_strides=(8,))  # prod = patch: fine
    with pytest.raises(InvalidConfigError, match="conv_strides"):
        VisionConfig(provider="conv", patch_size=8, crop_hw=(16, 32), conv_strides=(16,))
    with pytest.raises(InvalidConfigError, match="crop_hw"):
        VisionConfig(provider="conv", patch_size=8, crop_hw=(17, 32), conv_strides=(2,))
    with pytest.raises(InvalidConfigError, match="one stride"):
        VisionConfig(provider="conv", patch_size=8, crop_hw=(16, 32), conv_channels=(8, 8), conv_strides=(2,))
    with pytest.raises(InvalidConfigError, match="checkpoint_path") as info:
        VisionConfig(provider="conv", patch_size=8, crop_hw=(16, 32), checkpoint_path="dinov3.safetensors")
    assert isinstance(info.value, SpdPolicyError)
    with pytest.raises(SpdPolicyError, match="conv"):  # an unknown provider lists the choices
        VisionConfig(provider="resnet")


# --- trained with the policy


def test_conv_encoder_gets_gradients_from_the_policy_loss():
    model = make_policy(_tiny_conv_cfg()).train()
    batch = SyntheticTask(model.cfg, 2, seed=1).batch(0)
    model.loss(batch)["loss"].backward()
    grads = {n: p.grad for n, p in model.encoder.named_parameters()}
    assert grads and all(g is not None and g.abs().sum() > 0 for g in grads.values()), grads.keys()
    _, adamw = split_parameters(model)
    assert {n for n in adamw if n.startswith("encoder.")} == {f"encoder.{n}" for n in grads}


def test_a_training_step_changes_the_conv_encoder_and_leaves_dinov3_alone(tmp_path):
    conv = Trainer(_train_cfg(tmp_path / "conv", _tiny_conv_cfg()))
    dino = Trainer(_train_cfg(tmp_path / "dino", PolicyConfig.tiny()))
    # the output layer starts at zero, so the first step's gradient reaches only it: take two steps
    for trainer in (conv, dino):
        trainer.train_step()
    before = {"conv": _encoder_weights(conv.model), "dino": _encoder_weights(dino.model)}
    for trainer in (conv, dino):
        trainer.train_step()
    changed = [n for n, p in conv.model.encoder.named_parameters() if not torch.equal(p, before["conv"][n])]
    assert sorted(changed) == sorted(before["conv"])  # every conv weight moved
    # ... by its gradient, not only by weight decay: GroupNorm scales and biases have no decay
    assert "stem.1.weight" in changed and "stem.1.bias" in changed
    assert all(torch.equal(p, before["dino"][n]) for n, p in dino.model.encoder.named_parameters())
    # the EMA follows the conv encoder (and has no copy of the frozen one)
    assert {n for n in conv.ema.shadow if n.startswith("encoder.")} == {
        f"encoder.{n}" for n in before["conv"]
    }
    assert not any(n.startswith("encoder.") for n in dino.ema.shadow)


def test_cached_features_would_never_train_the_conv_encoder_and_are_refused(tmp_path):
    with pytest.raises(SpdPolicyError, match="online"):
        Trainer(_train_cfg(tmp_path, _tiny_conv_cfg(), encoder_mode="cached"))


def test_checkpoints_carry_the_conv_encoder_and_its_ema(tmp_path):
    trainer = Trainer(_train_cfg(tmp_path, _tiny_conv_cfg(), steps=2))
    trainer.run()
    folder = latest_checkpoint(tmp_path)
    rebuilt = load_policy(tmp_path, which="ema")
    assert rebuilt.cfg == trainer.cfg.model and rebuilt.cfg.vision.provider == "conv"
    for n, p in rebuilt.encoder.named_parameters():
        torch.testing.assert_close(p, trainer.ema.shadow[f"encoder.{n}"], rtol=0, atol=0, msg=n)
    raw = Policy(trainer.cfg.model)
    load_model_weights(raw, folder, which="model")
    for n, p in raw.encoder.named_parameters():
        assert torch.equal(p, dict(trainer.model.encoder.named_parameters())[n]), n
    # a checkpoint without the trained encoder is refused, not silently run with a random one
    sd = {
        k: v for k, v in load_file(str(folder / "model.safetensors")).items() if not k.startswith("encoder.")
    }
    save_file(sd, str(folder / "model.safetensors"))
    with pytest.raises(CheckpointError, match="encoder"):
        load_model_weights(Policy(trainer.cfg.model), folder)


def test_a_conv_checkpoint_runs_as_a_runtime_and_matches_the_full_forward(tmp_path):
    cfg = _tiny_conv_cfg()
    Trainer(_train_cfg(tmp_path, cfg, steps=2)).run()
    runtime = PolicyRuntime.load(tmp_path, norm=Normalization.identity(cfg.action_dim))
    runtime.reset()
    h, w = cfg.image_hw
    images = np.random.default_rng(0).integers(0, 256, (cfg.n_cameras, h, w, 3), dtype=np.uint8)
    q = np.zeros(cfg.action_dim)
    out = runtime.step(q, q, 0.0, images)
    assert out.shape == (cfg.execute_steps, cfg.action_dim) and np.isfinite(out).all()
    # the engine's conv path equals the full forward pass over the same history
    model = make_policy(cfg)
    batch = SyntheticTask(cfg, 1, seed=2).batch(0)
    noise = torch.randn(1, cfg.n_image_steps, cfg.chunk_size, cfg.action_dim)
    full = model.sample_actions(batch, noise)[:, :, : cfg.execute_steps]
    engine = InferenceEngine(model)
    got = list(replay_through_engine(engine, batch, noise).values())
    torch.testing.assert_close(torch.stack(got, dim=1), full, rtol=1e-4, atol=1e-4)


# --- the experiment configuration and its ablation


def test_experiment_config_is_all_trained_at_the_camera_resolution_with_about_1_8m_parameters():
    cfg = PolicyConfig.experiment()
    assert cfg.image_hw == (168, 224) and cfg.vision.provider == "conv" and cfg.vision.n_patches == 48
    assert cfg.seq_steps == 64 and cfg.attn_window_steps == 32 and cfg.chunk_size == 8
    with torch.device("meta"):
        model = Policy(cfg)
    counts = count_parameters(model)
    assert counts["total"] == pytest.approx(1.82e6, rel=0.01)  # the README's figure
    assert sum(p.numel() for p in model.parameters() if p.requires_grad) == counts["total"]
    assert PolicyConfig.experiment(n_layer=2).n_layer == 2  # overrides apply


def test_experiment_config_round_trips_through_json():
    for cfg in (PolicyConfig.experiment(), PolicyConfig.experiment(chunk_size=32, attn_window_steps=1)):
        again = PolicyConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
        assert again == cfg and isinstance(again.vision.conv_strides, tuple)


@pytest.mark.parametrize(("window", "chunk"), [(32, 8), (32, 32), (1, 8), (1, 32)])
def test_experiment_ablation_trains_a_step_and_runs_an_inference_step(window, chunk):
    cfg = PolicyConfig.experiment(attn_window_steps=window, chunk_size=chunk)
    model = make_policy(cfg).train()
    batch = SyntheticTask(cfg, 1, seed=0).batch(0)
    out = model.loss(batch)
    out["loss"].backward()
    assert torch.isfinite(out["loss"]) and model.encoder.proj.weight.grad.abs().sum() > 0
    # chunk s starts at step 8 s; its targets past the 64-step window are left out
    assert int(out["n_targets"]) == sum(min(chunk, 64 - 8 * s) for s in range(8))
    engine = InferenceEngine(model.eval())
    assert engine.capacity == 2 * window + -(-window // 8) * 12
    actions = engine.step(batch.proprio[:, 0], batch.prev_action[:, 0], 0.0, images=batch.images[:, 0])
    # c = 32 predicts 32 actions per chunk; the first execute_steps = 8 run before the next image step
    assert actions.shape == (1, cfg.execute_steps, 56) == (1, 8, 56) and torch.isfinite(actions).all()


def test_a_runtime_with_whole_chunks_open_loop_returns_actions_only_when_a_chunk_starts():
    cfg = _tiny_conv_cfg(chunk_size=32, execute_steps=16)
    runtime = PolicyRuntime(make_policy(cfg), Normalization.identity(cfg.action_dim))
    runtime.reset()
    h, w = cfg.image_hw
    images = np.zeros((cfg.n_cameras, h, w, 3), dtype=np.uint8)
    q = np.zeros(cfg.action_dim)
    returned = {}
    for k in range(cfg.seq_steps):
        out = runtime.step(q, q, k / cfg.rate_hz, images if runtime.is_image_step() else None)
        if out is not None:
            returned[k] = out.shape
    assert returned == {0: (16, 56), 16: (16, 56)}  # image steps 8 and 24 only observe
