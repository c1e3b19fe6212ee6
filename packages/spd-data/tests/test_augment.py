import numpy as np
import pytest

pytest.importorskip("torch", reason="the batch augmentations need the torch extra: spd-data[torch]")

import torch

from spd_data._augment import (
    KIND_CODES,
    mirror_batch,
    mirror_joint_tensor,
    swap_background,
    tint_instances,
)
from spd_data._loader import LoaderConfig, make_loader
from spd_sim.joints import mirror_joints


def _batch(sim_dataset, **kw):
    cfg = LoaderConfig(window_steps=64, batch_size=2, num_workers=0, samples_per_epoch=2, seed=1, **kw)
    return next(iter(make_loader(sim_dataset, cfg)))


def test_mirror_joint_tensor_matches_spd_sim_mirror_joints():
    x = np.random.default_rng(0).normal(size=(4, 7, 56)).astype(np.float32)
    np.testing.assert_array_equal(mirror_joint_tensor(torch.from_numpy(x)).numpy(), mirror_joints(x))


def test_mirroring_a_batch_twice_is_the_identity(sim_dataset):
    batch = _batch(sim_dataset)
    once = mirror_batch(batch)
    twice = mirror_batch(once)
    for key in ("proprio", "prev_action", "actions", "images", "masks"):
        assert torch.equal(twice[key], batch[key]), key
        assert not torch.equal(once[key], batch[key]), key


def test_mirroring_swaps_wrist_cameras_and_flips_images(sim_dataset):
    batch = _batch(sim_dataset)
    m = mirror_batch(batch)
    assert torch.equal(m["images"][:, :, 1], batch["images"][:, :, 2].flip(-1))
    assert torch.equal(m["images"][:, :, 0], batch["images"][:, :, 0].flip(-1))
    partial = mirror_batch(batch, torch.tensor([True, False]))
    assert torch.equal(partial["proprio"][1], batch["proprio"][1])
    assert torch.equal(partial["proprio"][0], m["proprio"][0])


def test_mirror_in_normalised_space_equals_mirror_of_raw_joints(sim_dataset):
    from spd_data._loader import WindowDataset

    ds = WindowDataset(sim_dataset, LoaderConfig(window_steps=64, load_images=False))
    st = ds.stats
    x = ds[(0, 0)]["proprio"]
    raw = x * st.proprio_std + st.proprio_mean
    mirrored_norm = mirror_joint_tensor(torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(
        mirrored_norm, (mirror_joints(raw) - st.proprio_mean) / st.proprio_std, atol=1e-4
    )


def test_tint_changes_only_object_pixels(sim_dataset):
    batch = _batch(sim_dataset)
    out = tint_instances(batch, torch.Generator().manual_seed(0), strength=0.8)
    kinds = batch["instance_kinds"]
    obj_id = int((kinds[0] == KIND_CODES["object"]).nonzero()[0])
    is_obj = (batch["masks"] == obj_id).unsqueeze(3).expand_as(batch["images"])
    assert is_obj.any()
    assert torch.equal(out["images"][~is_obj], batch["images"][~is_obj])
    assert not torch.equal(out["images"][is_obj], batch["images"][is_obj])
    again = tint_instances(batch, torch.Generator().manual_seed(0), strength=0.8)
    assert torch.equal(again["images"], out["images"])


def test_background_and_table_swap_leave_robot_and_object_pixels(sim_dataset):
    batch = _batch(sim_dataset)
    out = swap_background(batch, torch.Generator().manual_seed(0))
    kinds = batch["instance_kinds"][0]
    code = kinds[batch["masks"].long().clamp(0, 255)]  # both samples come from the one episode
    keep = (
        ((code == KIND_CODES["robot"]) | (code == KIND_CODES["object"]))
        .unsqueeze(3)
        .expand_as(batch["images"])
    )
    changed = (
        ((code == KIND_CODES["background"]) | (code == KIND_CODES["static"]))
        .unsqueeze(3)
        .expand_as(batch["images"])
    )
    assert torch.equal(out["images"][keep], batch["images"][keep])
    assert (out["images"][changed] != batch["images"][changed]).float().mean() > 0.5


def test_mirror_batch_images_equal_the_render_of_the_mirrored_state(robot):
    import mujoco

    import spd_sim
    from spd_data._mirror import mirror_robot_qpos
    from spd_data._render import CpuRenderer, instance_map

    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    d = mujoco.MjData(robot)
    q = robot.qpos0.copy()
    q[spd_sim.joint_qpos_adr(robot)] = spd_sim.joints.clip_to_limits(
        spd_sim.home_qpos() + np.random.default_rng(0).normal(0, 0.2, 56)
    )
    states = []
    for qq in (q, mirror_robot_qpos(robot, q)):
        d.qpos[:] = qq
        mujoco.mj_forward(robot, d)
        s = np.empty(mujoco.mj_stateSize(robot, spec))
        mujoco.mj_getState(robot, d, s, spec)
        states.append(s)
    r = CpuRenderer(robot)
    _, masks = r.render_batch(np.stack(states))
    r.close()
    names = instance_map(robot).names
    assert names == ("background", "left_arm", "right_arm")
    batch = {key: torch.zeros(1, 8, 56) for key in ("proprio", "prev_action", "actions")}
    batch["masks"] = torch.from_numpy(masks[:1]).unsqueeze(1)  # (B=1, S=1, K, H, W)
    mirrored = mirror_batch(batch)["masks"][0, 0].numpy()
    # mirror_batch keeps instance ids; in the mirrored render the arms trade ids (both are kind "robot")
    swap_ids = np.array([0, 2, 1], np.int16)
    agree = (swap_ids[mirrored] == masks[1]).mean(axis=(1, 2))
    assert np.all(agree > 0.99), agree  # measured: 1.0 for all three cameras
    assert (masks[0] > 0).mean() > 0.05  # the robot is in view


def test_augment_batch_changes_only_the_selected_samples_and_counts_them(sim_dataset):
    from spd_data._augment import augment_batch

    batch = _batch(sim_dataset)
    g = torch.Generator().manual_seed(0)
    out, counts = augment_batch(batch, g, {"tint": 1.0})
    kinds = batch["instance_kinds"][0]
    code = kinds[batch["masks"].long().clamp(0, 255)].unsqueeze(3).expand_as(batch["images"])
    obj = code == KIND_CODES["object"]
    assert torch.equal(out["images"][~obj], batch["images"][~obj])
    assert not torch.equal(out["images"][obj], batch["images"][obj])
    assert (int(counts["tint"]), int(counts["background"]), int(counts["mirror"])) == (2, 0, 0)
    # a sample without masks (a real episode) gets neither tint nor background, only the mirror
    no_masks = dict(batch, has_masks=torch.tensor([True, False]))
    out, counts = augment_batch(no_masks, g, {"tint": 1.0, "background": 1.0, "mirror": 1.0})
    assert torch.equal(out["images"][1], mirror_batch(batch)["images"][1])
    assert not torch.equal(out["images"][0], mirror_batch(batch)["images"][0])
    assert (int(counts["tint"]), int(counts["background"]), int(counts["mirror"])) == (1, 1, 2)
    # p = 0 everywhere: the batch unchanged
    same, counts = augment_batch(batch, g, {"tint": 0.0, "background": 0.0, "mirror": 0.0})
    assert torch.equal(same["images"], batch["images"]) and int(sum(counts.values())) == 0
    with pytest.raises(ValueError, match="valid"):
        augment_batch(batch, g, {"colour": 0.5})


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_augment_batch_runs_on_the_gpu_without_a_host_synchronisation(sim_dataset):
    from spd_data._augment import augment_batch

    batch = {k: v.cuda() for k, v in _batch(sim_dataset).items()}
    g = torch.Generator(device="cuda").manual_seed(0)
    probs = {"tint": 1.0, "background": 1.0, "mirror": 1.0}
    augment_batch(batch, g, probs)  # warm-up: the mirror map's device constants are copied once
    torch.cuda.set_sync_debug_mode("error")  # any device -> host wait raises
    try:
        out, counts = augment_batch(batch, g, probs)
    finally:
        torch.cuda.set_sync_debug_mode(0)
    assert out["images"].is_cuda and counts["mirror"].is_cuda
    assert int(counts["mirror"]) == 2
