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


def test_the_bench_loop_retargets_on_its_own_thread_and_records_rows():
    out = bench.run(["--scenes", "spelling_blocks", "--seconds", "1.0", "--quiet", "--baseline"])
    entry = out["scenes"]["spelling_blocks"]
    assert entry["retarget_thread"] and entry["retarget_errors"] == 0 and entry["rows_recorded"] > 60
    assert set(entry["baseline"]) == set(bench.BASELINE_KEYS)
    assert out["baseline_worst_tick_ms_p99"] == entry["baseline"]["tick_ms_p99"]


def test_the_push_operator_reaches_flat_bricks_from_above_and_tall_objects_from_the_side(retargeter):
    """Before the press mode the fingertip passed above loose Jenga bricks (0% contact in the VR bench)."""
    from spd_vr import Collection, CollectionConfig, SimLoop
    from spd_vr._collection_session import hand_contacts
    from spd_vr._push_operator import PushOperator

    for task, press in (("jenga_criss_cross", True), ("mugs_hang_mug", False)):
        col = Collection(CollectionConfig(scene=task.split("_")[0], task=task, out_dir=None, seed=0))
        sim = SimLoop(col, retargeter)
        push = PushOperator(task, col.sample.seed)
        assert push.press == press
        touched = 0
        for k in range(300):  # 5 s: the approach ends at 2.2 s
            sim.submit_hands(push.message(k + 1, k / 60.0))
            sim.tick()
            touched += hand_contacts(col.scene)[1]
        assert touched >= 30, (task, touched)
