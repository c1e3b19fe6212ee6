import json
import subprocess
import sys


def test_bench_sim_prints_one_json_object_with_named_units():
    r = subprocess.run(
        [sys.executable, "-m", "spd_sim._bench", "--scenes", "jenga", "--seconds", "0.3", "--quiet"],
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
    assert (
        result["jenga_tuning"]["rest"]["speedup_cpu"] > 0
        and result["jenga_tuning"]["touch"]["speedup_cpu"] > 0
    )
