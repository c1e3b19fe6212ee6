"""`render_dataset` without a `build_model` rebuilds each episode's scene from spd-sim's task registry."""

from __future__ import annotations

import json

import h5py
import numpy as np

from spd_data import SimEpisodeWriter, build_training_dataset, read_index, render_dataset
from spd_data._training_format import TrainingFormatConfig, task_scene_model
from spd_sim import tasks
from spd_sim.rates import CONTROL_DT_S


def test_default_build_model_renders_the_task_scene_with_its_objects(tmp_path):
    scene, sample = tasks.reset_task("jenga_tower_extract", seed=4)
    task_sample = json.loads(sample.to_json())
    with SimEpisodeWriter(tmp_path / "src" / "jenga.h5", scene.model, task_sample) as w:
        for i in range(72):  # 1.2 s at 60 Hz (kept spans are >= 1 s): 36 grid steps, 5 image steps
            w.append(10**9 + round(i * CONTROL_DT_S * 1e9), scene.qpos_robot, scene.data, (False, False))
            scene.step()
    assert task_scene_model(task_sample).nbody == scene.model.nbody
    out = tmp_path / "ds"
    report = build_training_dataset(tmp_path / "src", out, TrainingFormatConfig(image_stride=8))
    assert report.written == ["jenga_s0"], report
    assert render_dataset(out, progress=False) == 5
    entries, _ = read_index(out)
    assert entries[0].rendered
    with h5py.File(out / entries[0].file) as f:
        inst = json.loads(f.attrs["instances_json"])
        masks = f["masks"][:]
    assert "object" in set(inst["kinds"]), inst["kinds"]  # the bricks, not the robot alone
    objects = [i for i, kind in enumerate(inst["kinds"]) if kind == "object"]
    assert np.isin(masks, objects).any(), "some brick is in view of a camera"
