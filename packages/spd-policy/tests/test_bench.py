import json

import pytest

from spd_policy import _bench as bench
from spd_policy._model import PolicyConfig


def test_run_returns_a_json_dict_and_prints_nothing_when_quiet(capsys):
    result = bench.run(["--tiny", "--quiet", "--no-train", "--cpu-infer-chunks", "1", "--cpu-threads", "1"])
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""
    json.dumps(result)
    for key in ("device", "infer_tick_ms", "infer_chunk_ms", "parameters", "flops"):
        assert key in result
    assert set(result["infer_chunk_ms"]) >= {"p50", "p99"}
    assert result["errors"] == {}


def test_the_frozen_encoder_dominates_the_flops_of_a_published_step():
    f = bench.count_flops(PolicyConfig(), 64)
    assert f["tokens_per_window"] == 1152
    assert f["encoder_forward_flops"] > 0.5 * f["train_step_flops"]
    # ViT-B/16 on 145 tokens: about 2 x 86M x 145 multiply-adds per image, 6,144 images
    assert f["encoder_forward_flops"] == pytest.approx(6144 * 2 * 85e6 * 145, rel=0.15)


def test_peak_flops_are_known_for_hopper_cards():
    assert bench.peak_flops("NVIDIA H100 80GB HBM3") == 989e12
    assert bench.peak_flops("NVIDIA H200") == 989e12
    assert bench.peak_flops("cpu") is None


def test_the_trainable_conv_encoder_counts_forward_and_backward_in_the_experiment_step():
    f = bench.count_flops(PolicyConfig.experiment(), 8)
    # per 168 x 224 frame: 5x5/4 conv 3->16 at 42 x 56, 7x7/7 16->64, 3x3 64->64 and 1x1 64->64 at 6 x 8
    per_frame = 2 * (42 * 56 * 16 * 3 * 25 + 48 * 64 * 16 * 49 + 48 * 64 * 64 * 9 + 48 * 64 * 64)
    assert f["encoder_forward_flops"] == pytest.approx(8 * 8 * 3 * per_frame, rel=1e-6)
    assert f["train_step_flops"] == pytest.approx(3 * f["trainable_forward_flops"], rel=1e-9)
    assert f["trainable_forward_flops"] > f["encoder_forward_flops"]  # the encoder is part of it


def test_cpu_train_times_the_training_step_of_the_chosen_config(capsys):
    argv = ["--tiny", "--quiet", "--cpu-train", "--batch-size", "2", "--train-iters", "1", "--warmup", "0"]
    result = bench.run([*argv, "--chunk-size", "32", "--cpu-infer-chunks", "1", "--cpu-threads", "1"])
    assert result["errors"] == {} and result["chunk_size"] == 32
    assert result["train_cpu"]["train_step_ms"]["n"] == 1 and result["train_cpu"]["batch_size"] == 2
