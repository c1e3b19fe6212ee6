from spd_retarget import _bench as bench


def test_bench_returns_one_dict_of_named_quantities_with_units():
    result = bench.run(["--quiet", "--ticks", "20", "--warmup", "2", "--no-dex"])
    for key in ("tick_total_ms", "wrist_ik_ms", "hand_ik_ms"):
        assert set(result[key]) >= {"p50", "p99"} and result[key]["p50"] > 0
    assert "per_arm/lean/daqp" in result["wrist_ik_variants"]
    assert "mocap/steps=8" in result["hand_ik_variants"]
    assert result["hand_ik_default"] in result["hand_ik_variants"]
    assert "wrist_plain_mink_over_default_p50" in result["ratios"]
