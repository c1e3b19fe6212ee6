"""The training augmentations run inside spd-policy's training loop on spd-data's batches.

A rendered sim dataset (robot, table, free box: every instance kind) feeds `spd_policy.Trainer` through
`spd_data.policy_source`; a forward pre-hook on the model records the batch that reaches it, which is
compared with the loader's batch transformed independently (numpy, `spd_sim.joints.mirror_joints`).
"""

from __future__ import annotations

import json
import os

os.environ.setdefault("MENAGERIE_ROOT", "/work/shared/menagerie")
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest

pytest.importorskip("torch")
import torch

import spd_sim
from spd_sim.joints import mirror_joints

TASK_SAMPLE = {"scene": "robot_box", "task": "wave", "seed": 3, "params": {"amp_rad": 0.3}}


def _scene() -> mujoco.MjModel:
    spec = spd_sim.robot_spec()
    spec.worldbody.add_light(pos=[0.3, 0, 1.5], dir=[0, 0, -1])
    spec.worldbody.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.4, 0.6, 0.02], pos=[0.4, 0, -0.02]
    )
    box = spec.worldbody.add_body(name="box", pos=[0.42, 0.0, 0.03])
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.03, 0.03, 0.03], rgba=[0.2, 0.3, 0.9, 1])
    return spec.compile()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from spd_data import SimEpisodeWriter, TrainingFormatConfig, build_training_dataset, render_dataset

    model = _scene()
    src = tmp_path_factory.mktemp("aug_src")
    data = mujoco.MjData(model)
    adr = spd_sim.joint_qpos_adr(model)
    home = spd_sim.home_qpos()
    data.qpos[adr] = home
    mujoco.mj_forward(model, data)
    with SimEpisodeWriter(src / "ep.h5", model, TASK_SAMPLE, versions={"test": "1"}) as w:
        for i in range(160):  # 2.7 s at 60 Hz -> 80 grid steps
            cmd = spd_sim.joints.clip_to_limits(home + 0.3 * np.sin(i / 20 + np.arange(56)))
            w.append(10**9 + i * 16_666_667, cmd, data, (True, False))
            data.ctrl[:56] = cmd
            for _ in range(8):
                mujoco.mj_step(model, data)
    out = tmp_path_factory.mktemp("aug_ds")
    build_training_dataset(src, out, TrainingFormatConfig(image_stride=8))
    render_dataset(out, lambda sample: _scene(), progress=False)
    return out


def _config(tmp_path, dataset, steps=2, **augment):
    from spd_policy import AugmentConfig, PolicyConfig, TrainConfig

    return TrainConfig(
        run_dir=str(tmp_path / "run"),
        steps=steps,
        batch_size=2,
        device="cpu",
        dataset=str(dataset),
        log_every=1,
        ckpt_every=10**9,
        quiet=True,
        model=PolicyConfig.small(),
        augment=AugmentConfig(**augment),
    )


def _train_and_capture(cfg):
    from spd_data import policy_source
    from spd_policy import Trainer

    trainer = Trainer(cfg, policy_source(cfg, num_workers=0))
    seen = []
    trainer.model.register_forward_pre_hook(lambda module, args: seen.append(args[0]))
    summary = trainer.run()
    return seen, summary


def _loader_batches(cfg, n):
    """The loader's batches for the same config, without augmentation (same seed, same draws)."""
    import dataclasses

    from spd_data import policy_source
    from spd_policy import AugmentConfig

    plain = dataclasses.replace(cfg, augment=AugmentConfig(enabled=False))
    it = iter(policy_source(plain, num_workers=0))
    return [next(it) for _ in range(n)]


def test_two_steps_with_mirror_on_feed_the_model_the_mirrored_batch(tmp_path, dataset):
    cfg = _config(tmp_path, dataset, p_tint=0.0, p_background=0.0, p_mirror=1.0)
    seen, summary = _train_and_capture(cfg)
    assert len(seen) == 2
    for batch, raw in zip(seen, _loader_batches(cfg, 2)):
        for key in ("proprio", "prev_action", "actions"):
            want = mirror_joints(raw[key].numpy())  # normalised: the loader's stats are symmetrised
            np.testing.assert_allclose(getattr(batch, key).numpy(), want, atol=1e-6, err_msg=key)
            assert not np.allclose(getattr(batch, key).numpy(), raw[key].numpy())
        images = raw["images"].numpy()
        cams = list(spd_sim.CAMERA_NAMES)
        swapped = [
            cams.index({"left_wrist": "right_wrist", "right_wrist": "left_wrist"}.get(c, c)) for c in cams
        ]
        np.testing.assert_array_equal(batch.images.numpy(), images[:, :, swapped, :, :, ::-1])
        np.testing.assert_array_equal(batch.timestamps_s.numpy(), raw["timestamps_s"].numpy())
    log = json.loads((tmp_path / "run" / "augment.json").read_text())
    n = sum(b.batch_size for b in seen)  # 3 window starts per epoch: batches of 2, then 1
    assert (log["samples"], log["mirror"], log["tint"], log["background"]) == (n, n, 0, 0)
    assert summary["augment"]["mirror"] == n


def test_all_three_augmentations_run_and_are_counted_in_the_run_log(tmp_path, dataset):
    cfg = _config(tmp_path, dataset, steps=3, p_tint=1.0, p_background=1.0, p_mirror=1.0)
    seen, _ = _train_and_capture(cfg)
    raws = _loader_batches(cfg, 3)
    for batch, raw in zip(seen, raws):
        mirrored_raw = raw["images"].numpy()[:, :, [0, 2, 1], :, :, ::-1]
        assert (batch.images.numpy() != mirrored_raw).mean() > 0.2  # tint and background changed pixels
    log = json.loads((tmp_path / "run" / "augment.json").read_text())
    n = sum(b.batch_size for b in seen)
    assert log["enabled"] and log["samples"] == n
    assert log["tint"] == log["background"] == log["mirror"] == n
    assert log["probabilities"] == {"tint": 1.0, "background": 1.0, "mirror": 1.0}


def test_no_augment_trains_on_the_loaders_batches_unchanged(tmp_path, dataset):
    cfg = _config(tmp_path, dataset, enabled=False)
    seen, summary = _train_and_capture(cfg)
    for batch, raw in zip(seen, _loader_batches(cfg, 2)):
        assert torch.equal(batch.images, raw["images"])
        assert torch.equal(batch.proprio, raw["proprio"])
    assert summary["augment"]["enabled"] is False
    assert "off" in json.loads((tmp_path / "run" / "augment.json").read_text())["note"]


def test_the_cached_feature_mode_says_its_augmentations_are_drawn_once(tmp_path, dataset):
    import dataclasses

    cfg = dataclasses.replace(_config(tmp_path, dataset, steps=3), encoder_mode="cached", feature_pool_size=2)
    _, summary = _train_and_capture(cfg)
    log = summary["augment"]
    assert log["samples"] == 3 and log["pool_batches"] == 2  # two batches (2 + 1) encoded once, repeated
    assert "drawn once" in log["note"] and "drawn once" in log["mode"]
