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
