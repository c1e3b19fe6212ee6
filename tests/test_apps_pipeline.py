"""Cross-package: a scripted sim episode (spd-retarget -> spd-sim -> spd-data writer) becomes a training dataset
(spd-data build + render) whose loader batches are valid spd-policy batches, trains a step, and drives the
rolling-KV-cache engine in spd-vr's closed-loop rollout through spd-hw's speed clamp."""

from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "1")  # see spd_apps.cli._environment_defaults


def test_scripted_episode_to_policy_batch_to_closed_loop(tmp_path):
    import torch

    from spd_data import PolicyBatches, TrainingFormatConfig, build_training_dataset, render_dataset
    from spd_hw import JointSpeedClamp
    from spd_policy import Normalization, Policy, PolicyBatch, PolicyConfig, PolicyRuntime
    from spd_vr import rollout, run_scripted_episode

    # 2.5 s of the Jenga script: forming the pointing hand and the approach (no tower contact yet: fast).
    r = run_scripted_episode("jenga_tower_extract", 3, tmp_path / "episodes", max_duration_s=2.5)
    assert r.n_ticks == 150 and r.path is not None
    report = build_training_dataset(
        tmp_path / "episodes", tmp_path / "data", TrainingFormatConfig(image_stride=8)
    )
    assert report.invalid == [] and len(report.written) == 1  # 2.5 s is < the 10 s contact-free cut limit
    assert render_dataset(tmp_path / "data", progress=False) == 10  # 75 grid steps / 8

    cfg = PolicyConfig.small(seq_steps=32)
    source = PolicyBatches(str(tmp_path / "data"), cfg.seq_steps, batch_size=2)
    raw = next(iter(source))
    batch = PolicyBatch.from_mapping(raw).validate(
        joint_dim=cfg.action_dim, n_cameras=cfg.n_cameras, image_hw=cfg.image_hw, n_steps=cfg.seq_steps
    )
    assert batch.images.float().std() > 1.0, "rendered camera images, not the empty placeholders"
    torch.manual_seed(0)
    model = Policy(cfg)
    loss = model(batch)["loss"]
    loss.backward()
    assert torch.isfinite(loss)

    runtime = PolicyRuntime(model, Normalization.from_json(source.norm_stats))
    result = rollout(
        runtime,
        "jenga_tower_extract",
        5,
        clamp=JointSpeedClamp(arm_rad_s=2.0, hand_rad_s=6.0),
        duration_s=0.6,
        record_path=tmp_path / "rollout.h5",
    )
    assert result.n_steps == 18 and result.max_score == 3
    from spd_data import read_sim_episode

    ep = read_sim_episode(tmp_path / "rollout.h5")
    assert ep.complete and ep.n_ticks == 36
    # The speed clamp held every command within 2 rad/s (arms) of the previous one.
    step = np.abs(np.diff(ep.command[:, :6], axis=0)).max()
    assert step <= 2.0 / 30 + 1e-9
