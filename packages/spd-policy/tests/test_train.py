import csv
import importlib.util
import json

import pytest
import torch

from spd_policy import _finetune as finetune
from spd_policy import _train as train_mod
from spd_policy._checkpoint import latest_checkpoint, load_model_weights, load_policy
from spd_policy._errors import SpdPolicyError
from spd_policy._model import Policy, PolicyConfig
from spd_policy._synthetic import SyntheticTask
from spd_policy._train import TrainConfig, Trainer


def _cfg(tmp_path, steps, **kw) -> TrainConfig:
    model = kw.pop("model", None) or PolicyConfig.tiny(seq_steps=16)
    return TrainConfig(
        run_dir=str(tmp_path),
        steps=steps,
        batch_size=4,
        quiet=True,
        log_every=1,
        ckpt_every=10**9,
        model=model,
        **kw,
    )


def test_loss_falls_and_sampled_actions_recover_both_modes(tmp_path):
    model_cfg = PolicyConfig.tiny(seq_steps=16, n_layer=2, action_dim=4, proprio_dim=4)
    cfg = _cfg(tmp_path, 150, model=model_cfg)
    cfg.batch_size = 16
    cfg.optim.lr = 3e-3
    trainer = Trainer(cfg, SyntheticTask(model_cfg, 16, amplitude_from_image=False))
    losses = [trainer.train_step() for _ in range(cfg.total_steps)]
    assert sum(losses[-10:]) / 10 < 0.6 * sum(losses[:10]) / 10
    # sample with the EMA weights; the hidden sign of each chunk makes the targets +-1 + offset
    trainer.ema.copy_to(trainer.model)
    model = trainer.model.eval()
    batch = SyntheticTask(model_cfg, 64, seed=123, amplitude_from_image=False).batch(0)
    torch.manual_seed(0)
    actions = model.sample_actions(batch)  # (B, M, c, A)
    steps = model.layout(torch.device("cpu")).target_step
    offset = 0.3 * torch.tanh(batch.proprio)[:, steps]
    mode = (actions - offset).mean((-1, -2))  # (B, M): about +1 or -1
    assert 0.25 < (mode > 0).float().mean() < 0.75  # both modes are sampled
    assert mode[mode > 0].mean() == pytest.approx(1.0, abs=0.25)
    assert mode[mode < 0].mean() == pytest.approx(-1.0, abs=0.25)
    assert (mode.abs() < 0.5).float().mean() < 0.1  # not averaged into the middle


def test_checkpoint_round_trip_restores_model_and_ema_weights(tmp_path):
    trainer = Trainer(_cfg(tmp_path, 3))
    trainer.run()
    folder = latest_checkpoint(tmp_path)
    assert folder is not None and (folder / "model.safetensors").exists()
    fresh = Policy(trainer.cfg.model)
    load_model_weights(fresh, folder, which="model")
    for (n, a), b in zip(trainer.model.state_dict().items(), fresh.state_dict().values(), strict=True):
        assert torch.equal(a, b), n
    load_model_weights(fresh, folder, which="ema")
    for n, s in trainer.ema.shadow.items():
        assert torch.equal(dict(fresh.named_parameters())[n], s), n
    rebuilt = load_policy(tmp_path)  # config.json + EMA weights
    assert rebuilt.cfg == trainer.cfg.model
    assert all(
        torch.equal(a, b)
        for a, b in zip(rebuilt.state_dict().values(), fresh.state_dict().values(), strict=True)
    )


def test_resume_is_bit_exact(tmp_path):
    straight = Trainer(_cfg(tmp_path / "a", 6))
    straight.run()
    first = Trainer(_cfg(tmp_path / "b", 3))
    first.run()
    resumed = Trainer(_cfg(tmp_path / "b", 6))
    assert resumed.step == 3 and resumed.resumed_from is not None
    resumed.run()
    for (n, a), b in zip(
        straight.model.state_dict().items(), resumed.model.state_dict().values(), strict=True
    ):
        assert torch.equal(a, b), n
    for n, s in straight.ema.shadow.items():
        assert torch.equal(s, resumed.ema.shadow[n]), n
    rows_a = list(csv.DictReader((tmp_path / "a" / "loss.csv").open()))
    rows_b = list(csv.DictReader((tmp_path / "b" / "loss.csv").open()))
    assert [r["loss"] for r in rows_a] == [r["loss"] for r in rows_b]


def test_main_writes_loss_csv_png_and_per_task_steps(tmp_path, capsys):
    summary = train_mod.main(
        [
            "--tiny",
            "--task",
            "stack",
            "--task-steps",
            "stack=4",
            "--steps",
            "99",
            "--run-dir",
            str(tmp_path),
            "--log-every",
            "2",
            "--batch-size",
            "2",
        ]
    )
    assert summary["steps"] == 4 and summary["task"] == "stack"
    if importlib.util.find_spec("matplotlib") is not None:  # the PNG needs the plot extra, spd-policy[plot]
        assert (tmp_path / "loss.png").stat().st_size > 0
    else:
        assert not (tmp_path / "loss.png").exists()
    rows = list(csv.DictReader((tmp_path / "loss.csv").open()))
    assert [int(r["step"]) for r in rows] == [2, 4]
    assert "step/s" in capsys.readouterr().err


def test_finetune_requires_from_and_starts_at_the_checkpoint_ema(tmp_path):
    with pytest.raises(SpdPolicyError, match="--from"):
        finetune.main(["--tiny", "--run-dir", str(tmp_path / "ft")])
    pre = Trainer(_cfg(tmp_path / "pre", 2, model=PolicyConfig.tiny()))
    pre.run()
    ft = Trainer(_cfg(tmp_path / "ft", 2, model=PolicyConfig.tiny(), init_from=str(tmp_path / "pre")))
    assert ft.step == 0
    for n, s in pre.ema.shadow.items():
        assert torch.equal(dict(ft.model.named_parameters())[n], s), n
    summary = finetune.main(
        [
            "--tiny",
            "--from",
            str(tmp_path / "pre"),
            "--steps",
            "2",
            "--run-dir",
            str(tmp_path / "ft2"),
            "--quiet",
            "--batch-size",
            "2",
        ]
    )
    assert summary["steps"] == 2


def test_cached_encoder_mode_trains(tmp_path):
    cfg = _cfg(tmp_path, 3, encoder_mode="cached", feature_pool_size=2)
    trainer = Trainer(cfg)
    assert trainer.source.get(0).images is None and trainer.source.get(0).image_features is not None
    out = trainer.run()
    assert out["steps"] == 3


def test_an_unknown_encoder_mode_lists_the_choices(tmp_path):
    with pytest.raises(SpdPolicyError, match="online, cached"):
        Trainer(_cfg(tmp_path, 1, encoder_mode="frozen"))


@pytest.mark.slow
def test_the_same_entry_point_trains_under_torchrun_ddp(tmp_path):
    """Two CPU ranks (gloo) through torchrun, the checkpoint written by rank 0."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "ignore"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2", "--master-port", "29531",
           "-m", "spd_policy._train", "--tiny", "--steps", "2", "--batch-size", "4", "--device", "cpu", "--log-every", "1",
           "--run-dir", str(tmp_path), "--quiet"]  # fmt: skip
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    folder = latest_checkpoint(tmp_path)
    assert folder is not None and folder.name == "step_00000002"
    # one writer: rank 0 logs the mean loss over the ranks once per logged step
    rows = (tmp_path / "loss.csv").read_text().splitlines()[1:]
    assert [r.split(",")[0] for r in rows] == ["1", "2"]


def test_small_is_the_cpu_config_at_the_camera_resolution_and_dataset_needs_a_source(tmp_path):
    args = train_mod.build_parser().parse_args(["--small", "--window", "1", "--dataset", str(tmp_path)])
    cfg = train_mod.config_from_args(args)
    assert cfg.model == PolicyConfig.small(attn_window_steps=1) and cfg.model.image_hw == (168, 224)
    assert cfg.batch_size == 4 and cfg.dataset == str(tmp_path)
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(SpdPolicyError, match=r"spd_data:policy_source"):
        train_mod.main(["--dataset", str(tmp_path), "--run-dir", str(tmp_path / "run")])
    with pytest.raises(SpdPolicyError, match="--tiny or --small"):
        train_mod.config_from_args(train_mod.build_parser().parse_args(["--tiny", "--small"]))


def test_compile_blocks_is_a_flag_and_a_config_field(tmp_path):
    cfg = train_mod.config_from_args(train_mod.build_parser().parse_args(["--tiny", "--compile-blocks"]))
    assert cfg.compile_blocks and not cfg.compile_encoder
    assert TrainConfig.from_dict(cfg.to_dict()).compile_blocks


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_compiled_blocks_train_like_the_eager_model_on_gpu(tmp_path):
    losses = {}
    for compile_blocks in (False, True):
        cfg = _cfg(
            tmp_path / str(compile_blocks), 3, compile_blocks=compile_blocks, device="cuda", resume=False
        )
        trainer = Trainer(cfg)
        losses[compile_blocks] = torch.tensor([trainer.train_step() for _ in range(3)])
    torch.testing.assert_close(losses[True], losses[False], rtol=2e-2, atol=2e-2)  # bf16 autocast both


def test_config_flag_picks_the_preset_and_the_ablation_flags_are_recorded_in_the_run_config(tmp_path):
    argv = ["--config", "experiment", "--chunk-size", "32", "--window", "1", "--run-dir", str(tmp_path)]
    argv_open_loop = [*argv, "--execute-steps", "32"]
    cfg = train_mod.config_from_args(train_mod.build_parser().parse_args(argv))
    assert cfg.model == PolicyConfig.experiment(chunk_size=32, attn_window_steps=1)
    assert cfg.model.vision.provider == "conv" and cfg.model_preset == "experiment" and cfg.batch_size == 8
    again = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))  # as config.json stores it
    assert again == cfg and again.model.chunk_size == 32 and again.model.attn_window_steps == 1
    open_loop = train_mod.config_from_args(train_mod.build_parser().parse_args(argv_open_loop))
    assert open_loop.model == PolicyConfig.experiment(chunk_size=32, attn_window_steps=1, execute_steps=32)
    # --small stays an alias of --config small, --chunk of --chunk-size
    alias = train_mod.config_from_args(train_mod.build_parser().parse_args(["--small", "--chunk", "32"]))
    assert alias.model == PolicyConfig.small(chunk_size=32) and alias.model_preset == "small"
    plain = train_mod.config_from_args(train_mod.build_parser().parse_args([]))
    assert plain.model == PolicyConfig() and plain.model_preset == "published" and plain.batch_size == 64
    with pytest.raises(SpdPolicyError, match="contradicts --config experiment"):
        train_mod.config_from_args(train_mod.build_parser().parse_args(["--small", "--config", "experiment"]))
    with pytest.raises(SpdPolicyError, match="checkpoint_path"):  # the conv encoder takes no DINOv3 weights
        train_mod.config_from_args(
            train_mod.build_parser().parse_args(["--config", "experiment", "--vision-checkpoint", "w.pth"])
        )
    with pytest.raises(SystemExit):  # the ablation values are the paper's: w in {1, 32}, c in {8, 32}
        train_mod.build_parser().parse_args(["--chunk-size", "16"])
