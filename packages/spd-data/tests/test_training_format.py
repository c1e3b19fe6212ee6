import json

import h5py
import numpy as np
import pytest

from spd_data._errors import DatasetError
from spd_data._render import render_dataset
from spd_data._training_format import (
    TrainingFormatConfig,
    build_training_dataset,
    read_index,
    rebuild_index,
)


def build_robot_scene(task_sample):
    import spd_sim

    return spd_sim.robot_model()


def test_build_writes_sim_and_real_episodes_skips_bad_ones_and_indexes_them(
    tmp_path, record_sim_episode, make_real_episode
):
    src = tmp_path / "src"
    record_sim_episode(src / "sim0.h5", n_ticks=120)
    make_real_episode(src, "real0", duration_s=2.0)
    make_real_episode(src, "broken", skip=("command",))
    (src / "junk.h5").write_bytes(b"junk")
    out = tmp_path / "ds"
    report = build_training_dataset(src, out, TrainingFormatConfig(image_stride=8))
    assert sorted(report.written) == ["real0_s0", "sim0_s0"]
    assert sorted(b.path.name for b in report.invalid) == ["broken", "junk.h5"]
    entries, _index = read_index(out)
    by_id = {e.episode_id: e for e in entries}
    assert by_id["sim0_s0"].n_steps == 60 and not by_id["sim0_s0"].rendered
    assert by_id["real0_s0"].rendered and by_id["real0_s0"].scene == "kitchen"
    with h5py.File(out / by_id["real0_s0"].file) as f:
        assert f["images"].shape == (-(-by_id["real0_s0"].n_steps // 8), 3, 168, 224, 3)
        assert f["images"][0].max() > 0  # decoded JPEG pixels
        assert f["proprio"].dtype == np.float32 and f["proprio"].shape[1] == 56
    stats = json.loads((out / "stats.json").read_text())
    assert stats["n_steps"] == sum(e.n_steps for e in entries)
    # a second build keeps what is there (resume) and writes nothing new
    again = build_training_dataset(src, out, TrainingFormatConfig(image_stride=8))
    assert again.written == [] and sorted(again.kept) == ["real0_s0", "sim0_s0"]


def test_contact_cuts_split_a_sim_episode_into_spans(tmp_path, record_sim_episode):
    from spd_data._contact_cuts import ContactCutConfig

    # contact toggles every 150 ticks (2.5 s): with a 1 s limit the 2.5 s contact-free runs are cut
    record_sim_episode(tmp_path / "src" / "long.h5", n_ticks=600, revert_at=None, contact_every=150)
    cfg = TrainingFormatConfig(
        image_stride=8, cuts=ContactCutConfig(max_no_contact_s=1.0, keep_s=0.0, min_span_s=0.5)
    )
    report = build_training_dataset(tmp_path / "src", tmp_path / "ds", cfg)
    assert report.written == ["long_s0", "long_s1"]
    entries, _ = read_index(tmp_path / "ds")
    assert [e.n_steps for e in entries] == [75, 75]  # the two 2.5 s contact spans at 30 Hz
    assert report.cut_steps == 300 - 150


def test_render_fills_images_and_masks_and_resumes_where_it_stopped(tmp_path, record_sim_episode):
    record_sim_episode(tmp_path / "src" / "sim0.h5", n_ticks=96)
    out = tmp_path / "ds"
    build_training_dataset(tmp_path / "src", out, TrainingFormatConfig(image_stride=8))
    assert render_dataset(out, build_robot_scene, nworld=2, max_frames=2, progress=False) == 2
    with h5py.File(out / "episodes" / "sim0_s0.h5") as f:
        assert f["rendered"][:].tolist() == [True, True] + [False] * 4  # 48 steps, every 8th
    assert render_dataset(out, build_robot_scene, nworld=2, progress=False) == 4
    entries, _ = read_index(out)
    assert entries[0].rendered
    with h5py.File(out / entries[0].file) as f:
        masks = f["masks"][:]
        inst = json.loads(f.attrs["instances_json"])
        assert set(inst["kinds"]) == {"background", "robot"}
        # both robot instances are seen by the top camera, and the background too
        assert set(np.unique(masks[:, 0]).tolist()) == {0, 1, 2}
        assert f["images"][:, 0].max() > 0


def test_rebuild_index_lists_corrupt_episode_files_and_leaves_them_alone(tmp_path, record_sim_episode):
    record_sim_episode(tmp_path / "src" / "a.h5", n_ticks=90)
    out = tmp_path / "ds"
    build_training_dataset(tmp_path / "src", out, TrainingFormatConfig(image_stride=8))
    bad = out / "episodes" / "zz.h5"
    bad.write_bytes(b"broken")
    index = rebuild_index(out)
    assert [e["episode_id"] for e in index["episodes"]] == ["a_s0"]
    assert index["invalid"][0]["file"] == "episodes/zz.h5" and "zz.h5" in index["invalid"][0]["error"]
    assert bad.read_bytes() == b"broken"


def test_reading_a_folder_without_index_names_it(tmp_path):
    with pytest.raises(DatasetError, match=r"no index\.json"):
        read_index(tmp_path)


def test_jpeg_image_codec_stores_smaller_and_reads_back_close(tmp_path, make_real_episode):
    pytest.importorskip("torch", reason="reading back goes through the window loader: spd-data[torch]")
    from spd_data._loader import LoaderConfig, WindowDataset

    make_real_episode(tmp_path / "src", "r", duration_s=2.0)
    gz, jp = tmp_path / "gz", tmp_path / "jp"
    build_training_dataset(tmp_path / "src", gz, TrainingFormatConfig())
    build_training_dataset(tmp_path / "src", jp, TrainingFormatConfig(image_codec="jpeg", jpeg_quality=90))
    with h5py.File(gz / "episodes" / "r_s0.h5") as a, h5py.File(jp / "episodes" / "r_s0.h5") as b:
        assert b["images"].attrs["codec"] == "jpeg"
        assert b["images"].id.get_storage_size() < a["images"].id.get_storage_size() / 2
    x = WindowDataset(gz, LoaderConfig(window_steps=32))[(0, 0)]["images"].astype(int)
    y = WindowDataset(jp, LoaderConfig(window_steps=32))[(0, 0)]["images"].astype(int)
    assert x.shape == y.shape and np.abs(x - y).mean() < 3


def test_raw_image_codec_holds_the_same_pixels_as_gzip(tmp_path, make_real_episode):
    make_real_episode(tmp_path / "src", "r", duration_s=1.5)
    build_training_dataset(tmp_path / "src", tmp_path / "gz", TrainingFormatConfig())
    build_training_dataset(tmp_path / "src", tmp_path / "raw", TrainingFormatConfig(image_codec="raw"))
    with h5py.File(tmp_path / "gz/episodes/r_s0.h5") as a, h5py.File(tmp_path / "raw/episodes/r_s0.h5") as b:
        assert b["images"].compression is None and a["images"].compression == "gzip"
        np.testing.assert_array_equal(a["images"][:], b["images"][:])


def test_render_packs_episodes_of_one_scene_into_shared_batches_and_shards_agree(
    tmp_path, record_sim_episode
):
    """Two episodes of the same scene (6 image steps each) fill batches of 4 across the episode boundary;
    rendering in two shards (one per GPU in a run) gives the same pixels as one unsharded render."""
    import shutil

    from spd_data._render import CpuRenderer

    record_sim_episode(tmp_path / "src" / "sim0.h5", n_ticks=96)
    record_sim_episode(tmp_path / "src" / "sim1.h5", n_ticks=96, revert_at=None)
    ds = tmp_path / "ds"
    build_training_dataset(tmp_path / "src", ds, TrainingFormatConfig(image_stride=8))
    sharded = tmp_path / "ds_sharded"
    shutil.copytree(ds, sharded)

    batch_sizes = []
    render_batch = CpuRenderer.render_batch

    def counting(self, states, *a, **kw):  # the real renderer, observed
        batch_sizes.append(len(states))
        return render_batch(self, states, *a, **kw)

    CpuRenderer.render_batch = counting
    try:
        assert render_dataset(ds, build_robot_scene, nworld=4, progress=False) == 12
    finally:
        CpuRenderer.render_batch = render_batch
    assert batch_sizes == [4, 4, 4], "6 + 6 image steps in batches of 4 (one batch spans both episodes)"

    with pytest.raises(ValueError, match="shard must be"):
        render_dataset(sharded, build_robot_scene, shard=(2, 2))
    assert render_dataset(sharded, build_robot_scene, nworld=4, progress=False, shard=(0, 2)) == 6
    assert render_dataset(sharded, build_robot_scene, nworld=4, progress=False, shard=(1, 2)) == 6
    assert render_dataset(sharded, build_robot_scene, nworld=4, progress=False) == 0
    for name in ("sim0_s0.h5", "sim1_s0.h5"):
        with h5py.File(ds / "episodes" / name) as a, h5py.File(sharded / "episodes" / name) as b:
            assert a["rendered"][:].all() and b["rendered"][:].all()
            np.testing.assert_array_equal(a["masks"][:], b["masks"][:])
            np.testing.assert_array_equal(a["images"][:], b["images"][:])
    assert all(e.rendered for e in read_index(sharded)[0])


def test_source_paths_are_relative_to_the_dataset_root_and_render_from_another_directory(
    tmp_path, record_sim_episode, monkeypatch
):
    """Built from one working directory with relative paths, rendered (and merged) from another."""
    from spd_data._edit import merge_datasets

    work = tmp_path / "work"
    record_sim_episode(work / "src" / "sim0.h5", n_ticks=60, revert_at=None)
    monkeypatch.chdir(work)
    build_training_dataset("src", "ds", TrainingFormatConfig(image_stride=8))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert render_dataset(work / "ds", build_robot_scene, progress=False) == 4  # ceil(30 steps / 8)
    entries, _ = read_index(work / "ds")
    assert entries[0].source_path == "../src/sim0.h5"
    merge_datasets(tmp_path / "merged", [work / "ds"])
    merged, _ = read_index(tmp_path / "merged")
    assert merged[0].source_path == "../work/src/sim0.h5"
    assert merged[0].rendered


def test_joint_datasets_name_their_units_and_joints_and_sim_files_carry_the_task_sample(
    tmp_path, record_sim_episode, make_real_episode
):
    from spd_sim.joints import JOINT_NAMES

    task_sample = {"scene": "robot_only", "task": "wave", "seed": 7, "params": {"amp_rad": 0.3}}  # conftest's

    record_sim_episode(tmp_path / "src" / "sim0.h5", n_ticks=60, revert_at=None)
    make_real_episode(tmp_path / "src", "real0", duration_s=2.0)
    build_training_dataset(tmp_path / "src", tmp_path / "ds", TrainingFormatConfig(image_stride=8))
    for eid in ("sim0_s0", "real0_s0"):
        with h5py.File(tmp_path / "ds" / "episodes" / f"{eid}.h5") as f:
            for name in ("proprio", "actions"):
                assert f[name].attrs["units"] == "rad"
                assert tuple(f[name].attrs["joint_names"]) == JOINT_NAMES
            assert f["t_ns"].attrs["units"] == "ns"
            if eid.startswith("sim"):
                assert json.loads(f.attrs["task_sample_json"]) == task_sample
                assert f.attrs["seed"] == task_sample["seed"]
            else:
                assert f["frame_age_ns/top"].attrs["units"] == "ns"
                assert f["frame_stale/top"].attrs["limit_ns"] == 50_000_000
    with h5py.File(tmp_path / "src" / "sim0.h5") as f:  # the sim episode itself
        assert f["command"].attrs["units"] == "rad"
        assert tuple(f["command"].attrs["joint_names"]) == JOINT_NAMES
        cols = f["state"].attrs["robot_state_columns"]
        np.testing.assert_array_equal(cols, 1 + f.attrs["robot_qpos_adr"])  # after the time column
