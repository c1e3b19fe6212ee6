import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

pytest.importorskip("torch", reason="the window loader needs the torch extra: spd-data[torch]")

import torch

from spd_data._loader import LoaderConfig, WindowDataset, WindowSampler, make_loader
from spd_data._stats import NormStats
from spd_sim.rates import TRAIN_HZ


def test_batch_matches_the_policy_batch_layout(real_dataset):
    loader = make_loader(real_dataset, LoaderConfig(batch_size=2, num_workers=0, samples_per_epoch=2))
    batch = next(iter(loader))
    B, T, S = 2, 256, 32
    expect = {
        "proprio": ((B, T, 56), torch.float32),
        "prev_action": ((B, T, 56), torch.float32),
        "actions": ((B, T, 56), torch.float32),
        "timestamps_s": ((B, T), torch.float32),
        "valid": ((B, T), torch.bool),
        "image_step_index": ((B, S), torch.int64),
        "images": ((B, S, 3, 3, 168, 224), torch.uint8),
        "masks": ((B, S, 3, 168, 224), torch.int16),
    }
    for key, (shape, dtype) in expect.items():
        assert tuple(batch[key].shape) == shape and batch[key].dtype == dtype, key
    assert torch.equal(batch["image_step_index"][0], torch.arange(S) * 8)


def test_windows_hold_normalised_data_with_prev_action_shifted_by_one_step(real_dataset):
    ds = WindowDataset(real_dataset, LoaderConfig())
    stats = NormStats.from_json(json.loads((real_dataset / "stats.json").read_text())).symmetrized()
    e = ds.entries[0]
    sample = ds[(0, 16)]
    with h5py.File(real_dataset / e.file) as f:
        raw_p = f["proprio"][16 : 16 + 256]
        raw_a = f["actions"][15 : 16 + 256]
        img = f["images"][16 + 8 * 3]
        t_ns = f["t_ns"][16 : 16 + 256]
    n = len(raw_p)
    np.testing.assert_allclose(
        sample["proprio"][:n] * stats.proprio_std + stats.proprio_mean, raw_p, atol=1e-5
    )
    np.testing.assert_allclose(
        sample["actions"][:n] * stats.actions_std + stats.actions_mean, raw_a[1:], atol=1e-5
    )
    np.testing.assert_allclose(
        sample["prev_action"][:n],
        sample["actions"][:n] * 0 + (raw_a[:-1] - stats.actions_mean) / stats.actions_std,
        atol=1e-5,
    )
    np.testing.assert_allclose(sample["timestamps_s"][:n], (t_ns - t_ns[0]) * 1e-9, atol=1e-6)
    np.testing.assert_array_equal(sample["images"][3], img.transpose(0, 3, 1, 2))
    first = ds[(0, 0)]
    assert np.all(first["prev_action"][0] == 0)
    np.testing.assert_array_equal(first["prev_action"][1:], first["actions"][:-1])


def test_a_short_episode_is_padded_and_marked_invalid(real_dataset):
    ds = WindowDataset(real_dataset, LoaderConfig())
    i = next(i for i, e in enumerate(ds.entries) if e.n_steps < 256)
    n = ds.entries[i].n_steps
    s = ds[(i, 0)]
    assert s["valid"][:n].all() and not s["valid"][n:].any()
    assert np.all(s["proprio"][n:] == 0) and np.all(np.diff(s["timestamps_s"]) > 0)
    # padding continues the clock at the training rate (spd_sim.rates.TRAIN_HZ), not at a rate of its own
    np.testing.assert_allclose(np.diff(s["timestamps_s"][n - 1 :]), 1 / TRAIN_HZ, atol=2e-6)  # float32 s
    assert np.all(s["images"][-(-n // 8) :] == 0)


def test_sampling_is_deterministic_from_the_seed_and_independent_of_workers(real_dataset):
    ds = WindowDataset(real_dataset, LoaderConfig())
    assert WindowSampler(ds, seed=3).draws() == WindowSampler(ds, seed=3).draws()
    assert WindowSampler(ds, seed=3).draws() != WindowSampler(ds, seed=4).draws()
    s = WindowSampler(ds, seed=3, num_samples=50)
    epoch0 = s.draws()
    s.set_epoch(1)
    assert s.draws() != epoch0
    cfg = dict(batch_size=3, samples_per_epoch=6, seed=11, load_images=False)
    serial = [b["proprio"] for b in make_loader(real_dataset, LoaderConfig(num_workers=0, **cfg))]
    parallel = [b["proprio"] for b in make_loader(real_dataset, LoaderConfig(num_workers=2, **cfg))]
    assert len(serial) == 2 and all(torch.equal(a, b) for a, b in zip(serial, parallel))


def test_unrendered_sim_episodes_are_refused_for_image_loading(tmp_path, record_sim_episode):
    from spd_data._errors import DatasetError
    from spd_data._training_format import TrainingFormatConfig, build_training_dataset

    record_sim_episode(tmp_path / "src" / "a.h5", n_ticks=96)
    build_training_dataset(tmp_path / "src", tmp_path / "ds", TrainingFormatConfig(image_stride=8))
    with pytest.raises(DatasetError, match="not rendered yet"):
        WindowDataset(tmp_path / "ds")
    assert WindowDataset(tmp_path / "ds", LoaderConfig(load_images=False))[(0, 0)]["valid"].sum() == 48


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="pinned host memory needs a CUDA device")
def test_batches_are_pinned_when_cuda_is_present(real_dataset):
    batch = next(
        iter(make_loader(real_dataset, LoaderConfig(batch_size=2, num_workers=2, samples_per_epoch=2)))
    )
    assert batch["images"].is_pinned() and batch["proprio"].is_pinned()
    assert batch["images"].cuda(non_blocking=True).shape[0] == 2


_WITHOUT_TORCH = """
import sys
sys.modules["torch"] = None  # as if the `torch` extra were not installed: `import torch` fails
import spd_data
assert "torch" not in sys.modules or sys.modules["torch"] is None
spd_data.loader_norm_stats  # the statistics need no torch
for name in ("PolicyBatches", "policy_source"):
    try:
        getattr(spd_data, name)
    except spd_data.MissingDependencyError as e:
        assert isinstance(e, spd_data.SpdDataError) and isinstance(e, ImportError)
        print(e)
    else:
        raise SystemExit(name + " imported without torch")
"""


def test_without_torch_the_loader_raises_spd_datas_error_naming_the_extra():
    run = subprocess.run([sys.executable, "-c", _WITHOUT_TORCH], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 2 and all("pip install 'spd-data[torch]'" in line for line in lines), lines
