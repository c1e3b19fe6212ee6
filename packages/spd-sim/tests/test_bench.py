import json
import subprocess
import sys


def test_bench_sim_prints_one_json_object_with_named_units():
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "spd_sim._bench",
            "--scenes",
            "jenga",
            "--seconds",
            "0.3",
            "--repeats",
            "1",
            "--quiet",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    result = json.loads(r.stdout)
    jenga = result["scenes"]["jenga"]
    for key in ("steps_per_s", "realtime_factor", "bare_mj_step_steps_per_s", "wrapper_overhead_pct"):
        assert jenga[key] == jenga[key]  # a number, not NaN
    assert jenga["stable"] is True
    assert jenga["hand_object_contact_fraction"] >= 0.0
    # Every Jenga task layout, every motion, with the box-brick reference and the contact figures.
    assert set(result["scenes"]) == {
        "jenga",
        "jenga_criss_cross",
        "jenga_dominos",
        "jenga_handover_l2r",
        "jenga_hollow_tower",
    }
    for entry in result["scenes"].values():
        assert set(entry["motions"]) == {"rest", "touch", "push", "crush"}
        for m in entry["motions"].values():
            assert m["cpu_steps_per_s"] > 0 and m["mean_contacts"] >= 0
            assert 0.0 <= m["hand_object_contact_fraction"] <= 1.0
            # The touched cost: null exactly where no tick had a hand on an object.
            if m["hand_object_contact_fraction"] == 0.0:
                assert m["cpu_steps_per_s_in_contact"] is None
            else:
                assert m["cpu_steps_per_s_in_contact"] > 0
                assert m["mean_solver_iterations_in_contact"] >= 1
            assert m["reference_box_bricks"]["speedup_cpu"] > 0
        assert entry["worst_cpu_steps_per_s"] == min(m["cpu_steps_per_s"] for m in entry["motions"].values())
    # Issue 18's naive reference (0.98 box bricks, MuJoCo defaults) on the tower only.
    reference = result["scenes"]["jenga"]["issue_reference"]["motions"]
    assert set(reference) == {"rest", "push"}
    assert all(m["cpu_steps_per_s"] > 0 and m["cpu_realtime_factor"] > 0 for m in reference.values())
    assert not any("issue_reference" in e for n, e in result["scenes"].items() if n != "jenga")
    assert (
        result["jenga_tuning"]["rest"]["speedup_cpu"] > 0
        and result["jenga_tuning"]["touch"]["speedup_cpu"] > 0
    )
