"""The policy node's logic without sockets: spd-sim's `ClosedLoop` with spd-hw's `JointSpeedClamp`, ticked
at 60 Hz as the node ticks it (30 Hz steps, interpolated, clamped), and the camera decoding."""

from __future__ import annotations

import numpy as np

from spd_apps.policy_node import decode_rgb
from spd_hw import JointSpeedClamp
from spd_sim import ClosedLoop, joints


class _ConstantPolicy:
    """Always asks for the same far-away target: the commander must clamp and interpolate towards it."""

    def __init__(self, target):
        self.target = target
        self.steps = 0

    def reset(self):
        self.steps = 0

    def is_image_step(self):
        return self.steps % 8 == 0

    def step(self, q_rad, prev_action_rad, t_s, images=None):
        assert (images is not None) == self.is_image_step()
        self.steps += 1
        return np.tile(self.target, (8, 1)) if images is not None else None


def test_the_node_loop_starts_at_the_measured_pose_and_interpolates_clamped_steps():
    q0 = np.clip(np.zeros(joints.NUM_JOINTS), joints.JOINT_LIMITS_RAD[:, 0], joints.JOINT_LIMITS_RAD[:, 1])
    target = joints.JOINT_LIMITS_RAD[:, 1]
    clamp = JointSpeedClamp(1.0, 4.0)
    commander = ClosedLoop(_ConstantPolicy(target), clamp)
    prev = q0
    for _ in range(40):
        images = np.zeros((3, 168, 224, 3), np.uint8) if commander.needs_images() else None
        cmd = commander.tick(q0, images)
        assert np.all(np.abs(cmd - prev) <= clamp.limits_rad_s() / 60.0 + 1e-9)
        prev = cmd
    assert commander.counts["policy_steps"] == 20 and commander.counts["image_steps"] == 3
    moved = np.abs(prev - q0)
    np.testing.assert_allclose(moved, np.minimum(clamp.limits_rad_s() * 20 / 30, np.abs(target - q0)))


def test_camera_jpegs_decode_to_rgb_at_the_policys_image_size():
    import cv2

    rgb = np.zeros((336, 448, 3), np.uint8)
    rgb[..., 0] = 255  # red
    ok, buf = cv2.imencode(".jpg", rgb[..., ::-1])
    assert ok
    out = decode_rgb(buf.reshape(-1))
    assert out.shape == (168, 224, 3) and out.dtype == np.uint8
    assert out[..., 0].mean() > 240 and out[..., 2].mean() < 15


def _untrained_run(run):
    from spd_policy import Policy, PolicyConfig, save_checkpoint

    model = Policy(PolicyConfig.tiny())
    save_checkpoint(run, 0, model, dict(model.state_dict()), [], {"train": {"model": model.cfg.to_dict()}})
    return run


def test_runs_from_before_checkpoints_carried_statistics_read_the_run_folders_copy(tmp_path):
    """`spd train` used to copy the dataset's raw stats.json to <run>/norm_stats.json: symmetrised on load."""
    import json

    from spd_apps.policy_node import load_local_policy
    from spd_data import NormStats

    run = _untrained_run(tmp_path / "run")
    rng = np.random.default_rng(0)
    n = joints.NUM_JOINTS
    raw = NormStats(
        rng.normal(0, 1, n), rng.uniform(0.5, 2, n), rng.normal(0, 1, n), rng.uniform(0.5, 2, n), 9
    )
    (run / "norm_stats.json").write_text(json.dumps(raw.to_json()))
    runtime = load_local_policy(run)
    expect = raw.symmetrized()
    np.testing.assert_allclose(runtime.norm.actions_std, expect.actions_std, rtol=0, atol=0)
    np.testing.assert_allclose(runtime.norm.proprio_mean, expect.proprio_mean, rtol=0, atol=0)
    assert not np.allclose(runtime.norm.proprio_mean, raw.proprio_mean)  # the mirror average changed it


def test_a_checkpoint_without_any_statistics_names_norm_stats(tmp_path):
    import pytest

    from spd_apps.policy_node import load_local_policy

    with pytest.raises(FileNotFoundError, match="--norm-stats"):
        load_local_policy(_untrained_run(tmp_path / "run"))
