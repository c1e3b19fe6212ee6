"""LeRobot v3 export, opened by the real `lerobot` package in an isolated environment, and import back."""

import json
import shutil
import subprocess

import h5py
import numpy as np
import pytest

pytest.importorskip("pyarrow", reason="LeRobot export/import needs the lerobot extra: spd-data[lerobot]")

from spd_data._errors import DatasetError
from spd_data._lerobot_export import export_lerobot, import_lerobot
from spd_data._training_format import read_index

LEROBOT = "lerobot==0.4.4"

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
    cmd = [uv, "run", "--isolated", "--no-project", "--with", LEROBOT, "python"]
    try:
        probe = subprocess.run([*cmd, "-c", "import lerobot"], capture_output=True, text=True, timeout=600)
    except subprocess.TimeoutExpired:
        pytest.skip(f"creating an isolated {LEROBOT} environment took over 10 minutes (large torch download)")
    if probe.returncode != 0:
        pytest.skip(
            f"cannot create an isolated {LEROBOT} environment (offline?): {probe.stderr.strip()[-300:]}"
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


def test_export_refuses_a_dataset_with_unrendered_steps(tmp_path, record_sim_episode):
    from spd_data._training_format import TrainingFormatConfig, build_training_dataset

    record_sim_episode(tmp_path / "src" / "a.h5", n_ticks=96)
    build_training_dataset(tmp_path / "src", tmp_path / "ds", TrainingFormatConfig(image_stride=1))
    with pytest.raises(DatasetError, match="rendered"):
        export_lerobot(tmp_path / "ds", tmp_path / "out")
