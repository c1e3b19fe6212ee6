import numpy as np
import torch

from spd_data.augment import (
    KIND_CODES,
    mirror_batch,
    mirror_joint_tensor,
    swap_background,
    tint_instances,
)
from spd_data.loader import LoaderConfig, make_loader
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
    from spd_data.loader import WindowDataset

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
