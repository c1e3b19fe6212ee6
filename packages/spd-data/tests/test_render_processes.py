"""`render_dataset(processes=N)`: the episodes split over spawned processes give the files one process gives."""

from __future__ import annotations

import json
import shutil

import h5py
import numpy as np
import pytest

from spd_data import SimEpisodeWriter, build_training_dataset, read_index, render_dataset
from spd_data._errors import InvalidConfigError
from spd_data._training_format import TrainingFormatConfig
from spd_sim import tasks
from spd_sim.rates import CONTROL_DT_S


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """Three unrendered jenga episodes of different seeds (5 image steps each)."""
    root = tmp_path_factory.mktemp("render_processes")
    for seed in (1, 2, 3):
        scene, sample = tasks.reset_task("jenga_tower_extract", seed=seed)
        with SimEpisodeWriter(
            root / "src" / f"jenga{seed}.h5", scene.model, json.loads(sample.to_json())
        ) as w:
            for i in range(72):  # 1.2 s at 60 Hz: 36 grid steps, 5 image steps
                q = scene.qpos_robot + 0.002 * i * seed  # the robot moves: frames differ along the episode
                w.append(10**9 + round(i * CONTROL_DT_S * 1e9), q, scene.data, (False, False))
                scene.step(q)
    out = root / "ds"
    report = build_training_dataset(root / "src", out, TrainingFormatConfig(image_stride=8))
    assert len(report.written) == 3, report
    return root  # the dataset is root/ds; its index names the episodes relative to it (../src)


def _contents(ds) -> dict:
    entries, _ = read_index(ds)
    contents = {}
    for e in entries:
        with h5py.File(ds / e.file) as f:
            contents[e.episode_id] = (
                e.rendered,
                f["images"][:],
                f["masks"][:],
                f["rendered"][:],
                f.attrs["instances_json"],
            )
    return contents


def test_two_processes_render_the_same_arrays_as_one(dataset, tmp_path):
    one, two = tmp_path / "one" / "ds", tmp_path / "two" / "ds"
    shutil.copytree(dataset, one.parent)
    shutil.copytree(dataset, two.parent)
    assert render_dataset(one, progress=False, processes=1) == 15
    assert render_dataset(two, progress=False, processes=2) == 15
    a, b = _contents(one), _contents(two)
    assert sorted(a) == sorted(b) and len(a) == 3
    for episode in a:
        rendered, images, masks, flags, inst = a[episode]
        assert rendered and flags.all() and images.any()
        assert b[episode][0] == rendered
        np.testing.assert_array_equal(b[episode][1], images)
        np.testing.assert_array_equal(b[episode][2], masks)
        np.testing.assert_array_equal(b[episode][3], flags)
        assert b[episode][4] == inst
    first = next(iter(a.values()))[1]
    assert not np.array_equal(first[0], first[-1])  # the frames see the motion: a real comparison
    assert render_dataset(two, progress=False, processes=2) == 0  # everything rendered: nothing to do


def test_bad_process_counts_and_partial_renders_are_refused(dataset, tmp_path):
    ds = tmp_path / "copy" / "ds"
    shutil.copytree(dataset, ds.parent)
    with pytest.raises(InvalidConfigError, match="processes must be >= 1"):
        render_dataset(ds, progress=False, processes=0)
    with pytest.raises(InvalidConfigError, match="max_frames"):
        render_dataset(ds, progress=False, processes=2, max_frames=3)
