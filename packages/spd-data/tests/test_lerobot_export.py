"""LeRobot v3 export, opened by the real `lerobot` package in an isolated environment, and import back."""

import json
import shutil
import subprocess
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("pyarrow", reason="LeRobot export/import needs the lerobot extra: spd-data[lerobot]")

from spd_data._errors import DatasetError
from spd_data._lerobot_export import export_lerobot, import_lerobot
from spd_data._training_format import read_index

LEROBOT_REQUIREMENTS = Path(__file__).with_name("lerobot-reader.txt")
"""The reader's pinned lerobot (one requirement line), shared with `.ci/run`, which creates its environment."""
LEROBOT = next(
    line.strip() for line in LEROBOT_REQUIREMENTS.read_text().splitlines() if line.strip() and line[0] != "#"
)

_READER = r"""
import json, sys
import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset
ds = LeRobotDataset("local/spd_export", root=sys.argv[1], video_backend="pyav")
out = {"len": len(ds), "episodes": ds.meta.total_episodes, "fps": ds.fps, "keys": sorted(ds.meta.video_keys)}
states, frames = [], []
for i in range(len(ds)):
    item = ds[i]
    states.append(item["observation.state"].numpy().tolist())
    if i in (0, len(ds) - 1):
        frames.append([item[k].shape[-2:] == (168, 224) for k in ds.meta.video_keys])
        out.setdefault("image_mean", []).append(float(item["observation.images.top"].float().mean()))
out["states"] = states
out["frames_ok"] = frames
out["task"] = ds[0]["task"]
print("RESULT" + json.dumps(out))
"""


def _lerobot_env_or_skip() -> list[str]:
    uv = shutil.which("uv")
    if uv is None:
        pytest.skip("uv is not on PATH: cannot create the isolated lerobot environment")
    # Offline: nothing downloads in tests. The environment comes from uv's cache, where `.ci/run` (or the
    # command in the skip reason) put it.
    cmd = [
        uv,
        "run",
        "--offline",
        "--isolated",
        "--no-project",
        "--with-requirements",
        str(LEROBOT_REQUIREMENTS),
        "python",
    ]
    try:
        probe = subprocess.run([*cmd, "-c", "import lerobot"], capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired:
        pytest.skip(f"opening the cached isolated {LEROBOT} environment took over 10 minutes")
    if probe.returncode != 0:
        create = " ".join(c for c in cmd if c != "--offline")
        pytest.skip(
            f"no cached isolated {LEROBOT} environment (create it once, online: {create} -c 'import lerobot'):"
            f" {probe.stderr.strip()[-300:]}"
        )
    return cmd


@pytest.fixture(scope="module")
def small_real_dataset(tmp_path_factory, make_real_episode_module):
    from spd_data._training_format import build_training_dataset

    src = tmp_path_factory.mktemp("lr_src")
    make_real_episode_module(src, "real_x", duration_s=2.0, seed=5)
    make_real_episode_module(src, "real_y", duration_s=1.5, seed=6)
    out = tmp_path_factory.mktemp("lr_ds")
    build_training_dataset(src, out)
    return out


@pytest.mark.slow
def test_export_opens_and_iterates_with_the_real_lerobot_reader(small_real_dataset, tmp_path):
    real_dataset = small_real_dataset
    out = tmp_path / "lerobot"
    info = export_lerobot(real_dataset, out)
    cmd = _lerobot_env_or_skip()
    script = tmp_path / "read.py"
    script.write_text(_READER)
    run = subprocess.run([*cmd, str(script), str(out)], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.split("RESULT", 1)[1])
    entries, _ = read_index(real_dataset)
    assert result["len"] == info["total_frames"] == sum(e.n_steps for e in entries)
    assert result["episodes"] == len(entries) and result["fps"] == 30
    assert result["task"] == "pour"
    assert all(all(ok) for ok in result["frames_ok"])
    with h5py.File(real_dataset / entries[0].file) as f:
        proprio = f["proprio"][:]
    np.testing.assert_allclose(np.array(result["states"][: len(proprio)]), proprio, atol=1e-6)


def test_export_then_import_round_trips_joints_and_images(small_real_dataset, tmp_path):
    real_dataset = small_real_dataset
    out = tmp_path / "lerobot"
    export_lerobot(real_dataset, out)
    ids = import_lerobot(out, tmp_path / "imported")
    src_entries, _ = read_index(real_dataset)
    assert sorted(ids) == sorted(e.episode_id for e in src_entries)
    e = src_entries[0]
    with h5py.File(real_dataset / e.file) as a, h5py.File(tmp_path / "imported" / e.file) as b:
        np.testing.assert_array_equal(a["proprio"][:], b["proprio"][:])
        np.testing.assert_array_equal(a["actions"][:], b["actions"][:])
        # MPEG-4 is lossy: frames agree on average within a few grey levels
        diff = np.abs(a["images"][:].astype(int) - b["images"][:].astype(int)).mean()
        assert diff < 8


def test_import_refuses_another_robot(small_real_dataset, tmp_path):
    real_dataset = small_real_dataset
    out = tmp_path / "lerobot"
    export_lerobot(real_dataset, out)
    info = json.loads((out / "meta/info.json").read_text())
    info["robot_type"] = "koch"
    (out / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match=r"robot_type 'koch'"):
        import_lerobot(out, tmp_path / "imported")


def _video_frames(path) -> np.ndarray:
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame[..., ::-1])
    cap.release()
    return np.array(frames)


def test_the_default_stride_8_sim_dataset_exports_every_step_with_the_prompt_as_task(tmp_path, robot):
    """The pipeline's default (images every 8th step, rendered): the export renders the other steps from
    the source states, at 30 fps, and LeRobot's task is the registry's natural-language prompt."""
    import mujoco
    import pyarrow.parquet as pq

    import spd_sim
    from spd_data import SimEpisodeWriter
    from spd_data._render import render_dataset
    from spd_data._training_format import TrainingFormatConfig, build_training_dataset

    name = "jenga_tower_extract"
    prompt = spd_sim.tasks.get(name).prompt_for({})
    assert prompt != name
    sample = {"task": name, "scene": "jenga", "seed": 4, "values": {}}
    d = mujoco.MjData(robot)
    d.qpos[spd_sim.joint_qpos_adr(robot)] = spd_sim.home_qpos()
    with SimEpisodeWriter(tmp_path / "src" / "ep.h5", robot, sample, versions={"t": "1"}) as w:
        for i in range(60):
            cmd = spd_sim.joints.clip_to_limits(spd_sim.home_qpos() + 0.4 * np.sin(i / 9 + np.arange(56)))
            w.append(10**9 + i * 16_666_667, cmd, d, (False, False))
            d.ctrl[:56] = cmd
            for _ in range(8):
                mujoco.mj_step(robot, d)
    ds = tmp_path / "ds"
    build_training_dataset(tmp_path / "src", ds, TrainingFormatConfig(image_stride=8))
    render_dataset(ds, lambda s: robot, progress=False)
    (e,) = read_index(ds)[0]
    assert e.image_stride == 8 and e.rendered
    info = export_lerobot(ds, tmp_path / "lr", build_model=lambda s: robot)
    assert info["fps"] == 30 and info["total_frames"] == e.n_steps == 30
    assert info["spd/frames_made"] == 30 * 3
    tasks = pq.read_table(tmp_path / "lr" / "meta/tasks.parquet").to_pydict()
    assert tasks["task"] == [prompt]  # the (pandas) index column LeRobot reads as the task string
    rows = pq.read_table(tmp_path / "lr" / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert rows[0]["tasks"] == [prompt] and rows[0]["spd/task"] == name
    video = _video_frames(tmp_path / "lr" / "videos/observation.images.top/chunk-000/file-000.mp4")
    assert len(video) == 30
    with h5py.File(ds / e.file) as f:
        stored = f["images"][:, 0]  # steps 0, 8, 16, 24
    diff = np.abs(video[::8].astype(int) - stored.astype(int)).mean()
    assert diff < 8  # the rendered steps equal the stored ones (up to MPEG-4 loss)
    assert np.abs(video[1:].astype(int) - video[:-1].astype(int)).mean() > 0.1  # every step its own frame


def test_a_real_dataset_at_image_stride_8_exports_every_steps_held_frame(tmp_path, make_real_episode):
    from spd_data._training_format import TrainingFormatConfig, build_training_dataset

    make_real_episode(tmp_path / "src", "r8", duration_s=2.0, seed=3)
    build_training_dataset(tmp_path / "src", tmp_path / "ds", TrainingFormatConfig(image_stride=8))
    build_training_dataset(tmp_path / "src", tmp_path / "ds1", TrainingFormatConfig(image_stride=1))
    info = export_lerobot(tmp_path / "ds", tmp_path / "lr")
    (e,) = read_index(tmp_path / "ds1")[0]
    assert info["total_frames"] == e.n_steps and info["spd/frames_made"] == e.n_steps * 3
    video = _video_frames(tmp_path / "lr" / "videos/observation.images.left_wrist/chunk-000/file-000.mp4")
    with h5py.File(tmp_path / "ds1" / e.file) as f:
        every_step = f["images"][:, 1]
    assert len(video) == e.n_steps
    assert np.abs(video.astype(int) - every_step.astype(int)).mean() < 8
