import json

from spd_hw import _bench as bench


def test_bench_returns_one_json_dict_with_units_in_the_keys():
    out = bench.run(["--quick", "--quiet", "--seconds", "0.3", "--round-trips", "40"])
    json.dumps(out)
    for key in (
        "wire_command_rtt_p50_us",
        "wire_camera_set_rtt_p99_us",
        "loop_250hz_jitter_p99_us",
        "loop_60hz_rate_hz",
        "can_raw_frames_per_s",
        "can_servo_rate_hz",
        "wire_command_rtt_ratio_vs_raw_p50",
        "camera_capture_p50_us",
        "scene_servo_steps_per_s",
        "scene_follower_actuation_steps_per_s",
        "scene_follower_actuation_cost_ratio",
    ):
        assert key in out and out[key] > 0
