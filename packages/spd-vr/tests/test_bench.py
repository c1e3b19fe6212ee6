"""The benchmark runs end to end and reports every figure it documents (numbers are not asserted)."""

from spd_vr import _bench as bench


def test_bench_reports_tick_time_frame_size_and_latency_per_scene():
    out = bench.run(["--scenes", "jenga", "--seconds", "1.5", "--quiet"])
    jenga = out["scenes"]["jenga"]
    for key in (
        "tick_ms_p50",
        "tick_ms_p99",
        "tick_cpu_ms_p50",
        "tick_cpu_ms_p99",
        "retarget_ms_p50",
        "pose_frame_bytes",
        "mesh_bytes",
        "latency_ms_p50",
        "latency_ms_p99",
        "pose_rate_hz",
    ):
        assert key in jenga and jenga[key] == jenga[key], key  # present and not NaN
    assert jenga["pose_frame_bytes"] == 24 + 28 * jenga["bodies"]
    assert jenga["pose_rate_hz"] > 0 and jenga["rejected"] == {}  # the figure itself is not asserted
    assert jenga["task"] == "jenga_tower_extract" and jenga["hands"] == "push"
    # One entry per Jenga task layout, each with the fraction of frames with a hand on an object.
    assert set(out["scenes"]) == {"jenga", *bench.bench_tasks("jenga")[1:]}
    assert all(0.0 <= e["hand_contact_fraction"] <= 1.0 for e in out["scenes"].values())
    assert out["worst_tick_ms_p99"] == max(e["tick_ms_p99"] for e in out["scenes"].values())
