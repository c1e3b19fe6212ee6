"""LeRobot dataset (v3.0 layout) export and import, written with pyarrow + OpenCV (the `lerobot` extra).

lerobot itself stays out of the workspace (its pins clash with ours: torch < 2.11, opencv < 4.13); the
interop test opens the export with the real `lerobot==0.4.4` in an isolated environment.

Export layout (`codebase_version` "v3.0", one data file and one video per camera per episode):

    meta/info.json                      features, fps 30, robot_type, paths, totals, splits
    meta/stats.json                     mean/std/min/max/count of observation.state and action
    meta/tasks.parquet                  index = task string, column task_index
    meta/episodes/chunk-000/file-000.parquet   one row per episode: length, tasks, data/video file indices,
                                        dataset_from_index/to_index, videos/<key>/from_timestamp/to_timestamp
    data/chunk-CCC/file-EEE.parquet     per frame: observation.state (56 f32), action (56 f32), timestamp,
                                        frame_index, episode_index, index, task_index
    videos/observation.images.<cam>/chunk-CCC/file-EEE.mp4   224x168 MPEG-4 (OpenCV 'mp4v'), 30 fps

`observation.state` is the training format's proprio [rad], `action` its actions [rad] (not normalised).
Every grid step is exported at 30 fps. Where the dataset stores images only every `image_stride` steps (the
default pipeline: 8), the export makes the frames it needs without changing the dataset: sim episodes are
rendered at every step from their source episode's states (`build_model`, `backend` as in
`render_dataset`), real episodes decode every step's held camera frame from their source episode. LeRobot's
`task` (tasks.parquet, each episode's `tasks`) is the task's natural-language prompt (the training file's
`prompt` attribute: spd-sim's task registry for the sampled values); the registry name is kept as
`spd/task` in the episode rows.
Masks are not exported (LeRobot has no such feature). `import_lerobot` reads such a dataset back into the
training format when its robot matches (robot_type and the 56 joint names).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from spd_data._errors import DatasetError, MissingDependencyError
from spd_data._training_format import (
    EPISODES_DIR,
    IMAGE_HW,
    EpisodeEntry,
    read_images,
    read_index,
    rebuild_index,
    relative_source_path,
    source_file,
    task_prompt,
    task_scene_model,
)
from spd_sim import CAMERA_NAMES
from spd_sim.joints import JOINT_NAMES, NUM_JOINTS
from spd_sim.rates import TRAIN_HZ

ROBOT_TYPE = "spd_bimanual_yam_pro_sharpa_wave"
FPS = TRAIN_HZ
"""LeRobot frames per second: the training grid."""
CHUNKS_SIZE = 1000
CODEBASE_VERSION = "v3.0"
VIDEO_KEYS = tuple(f"observation.images.{c}" for c in CAMERA_NAMES)


def _deps():
    try:
        import cv2
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as e:
        raise MissingDependencyError(e.name or "pyarrow", "lerobot", "LeRobot export/import") from e
    return pa, pq, cv2


def _chunk_file(ep: int) -> tuple[int, int]:
    return ep // CHUNKS_SIZE, ep % CHUNKS_SIZE


def _features() -> dict[str, Any]:
    h, w = IMAGE_HW
    video_info = {
        "video.height": h,
        "video.width": w,
        "video.codec": "mpeg4",
        "video.pix_fmt": "yuv420p",
        "video.is_depth_map": False,
        "video.fps": FPS,
        "video.channels": 3,
        "has_audio": False,
    }
    feats: dict[str, Any] = {
        "observation.state": {"dtype": "float32", "shape": [NUM_JOINTS], "names": list(JOINT_NAMES)},
        "action": {"dtype": "float32", "shape": [NUM_JOINTS], "names": list(JOINT_NAMES)},
    }
    for key in VIDEO_KEYS:
        feats[key] = {
            "dtype": "video",
            "shape": [h, w, 3],
            "names": ["height", "width", "channels"],
            "info": video_info,
        }
    for key, dtype in (
        ("timestamp", "float32"),
        ("frame_index", "int64"),
        ("episode_index", "int64"),
        ("index", "int64"),
        ("task_index", "int64"),
    ):
        feats[key] = {"dtype": dtype, "shape": [1], "names": None}
    return feats


def _write_video(path: Path, frames_rgb: np.ndarray, cv2) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    h, w = frames_rgb.shape[1:3]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (w, h))
    if not writer.isOpened():
        raise DatasetError(f"{path}: OpenCV could not open an mp4v video writer")
    for frame in frames_rgb:
        writer.write(np.ascontiguousarray(frame[..., ::-1]))
    writer.release()


def _every_step_frames(
    root: Path, e: EpisodeEntry, f: h5py.File, build_model: Callable[[dict[str, Any]], Any], backend: str
) -> np.ndarray:
    """(T, K, H, W, 3) uint8 RGB of every grid step of one training episode: the stored images when it
    holds every step, else rendered (sim) or decoded (real) from its source episode."""
    if e.image_stride == 1 and e.rendered:
        return np.stack([read_images(f, i) for i in range(f["images"].shape[0])])
    source = source_file(root, e.source_path)
    if e.source_kind == "sim":
        from spd_data._render import make_renderer
        from spd_data._sim_episode import read_sim_episode

        src = read_sim_episode(source)
        built = build_model(src.task_sample)
        renderer = make_renderer(built[0] if isinstance(built, tuple) else built, backend)  # type: ignore[arg-type]
        try:
            states = np.asarray(src.state)[f["source_index/tick"][:]]
            return np.concatenate(
                [renderer.render_batch(states[i : i + 64])[0] for i in range(0, len(states), 64)]
            )
        finally:
            renderer.close()
    if e.source_kind == "real":
        from spd_data._real_episode import read_real_episode
        from spd_data._training_format import _decode_frames

        src = read_real_episode(source)
        cams = json.loads(f.attrs["cameras"])
        return np.stack(
            [
                _decode_frames(src.streams[f"cam_{c}"].data["jpeg"], f[f"source_index/{c}"][:], source)
                for c in cams
            ],
            axis=1,
        )
    raise DatasetError(
        f"{root / e.file}: images every {e.image_stride} steps and no source to make the others from "
        f"(source_kind {e.source_kind!r}); LeRobot video needs every step"
    )


def export_lerobot(
    dataset: str | os.PathLike,
    out: str | os.PathLike,
    *,
    overwrite: bool = False,
    build_model: Callable[[dict[str, Any]], Any] = task_scene_model,
    backend: str = "cpu",
) -> dict[str, Any]:
    """Export a training dataset to a LeRobot v3.0 dataset at `out`: every grid step at 30 fps, frames the
    dataset does not hold (image stride > 1, unrendered) rendered or decoded from the source episodes
    (`build_model` maps a task sample to the scene model, as in `render_dataset`). The info's
    `spd/frames_made` counts those frames."""
    pa, pq, cv2 = _deps()
    root, out = Path(dataset), Path(out)
    entries, _ = read_index(root)
    if out.exists():
        if not overwrite:
            raise DatasetError(f"{out}: exists already (pass overwrite=True to replace it)")
        shutil.rmtree(out)
    prompts = []
    for e in entries:
        with h5py.File(root / e.file, "r") as f:
            prompts.append(_prompt_of(f, e))
    tasks = sorted(set(prompts))
    task_index = {t: i for i, t in enumerate(tasks)}
    ep_rows: list[dict[str, Any]] = []
    all_state, all_action = [], []
    index0 = 0
    vec = pa.list_(pa.float32(), NUM_JOINTS)
    frames_made = 0
    for ep, e in enumerate(entries):
        with h5py.File(root / e.file, "r") as f:
            state = f["proprio"][:].astype(np.float32)
            action = f["actions"][:].astype(np.float32)
            images = _every_step_frames(root, e, f, build_model, backend)
            if not (e.image_stride == 1 and e.rendered):
                frames_made += images.shape[0] * images.shape[1]
        n = len(state)
        all_state.append(state)
        all_action.append(action)
        chunk, file = _chunk_file(ep)
        frame = np.arange(n, dtype=np.int64)
        table = pa.table(
            {
                "observation.state": pa.FixedSizeListArray.from_arrays(
                    pa.array(state.reshape(-1)), NUM_JOINTS
                ).cast(vec),
                "action": pa.FixedSizeListArray.from_arrays(pa.array(action.reshape(-1)), NUM_JOINTS).cast(
                    vec
                ),
                "timestamp": pa.array((frame / FPS).astype(np.float32)),
                "frame_index": pa.array(frame),
                "episode_index": pa.array(np.full(n, ep, np.int64)),
                "index": pa.array(index0 + frame),
                "task_index": pa.array(np.full(n, task_index[prompts[ep]], np.int64)),
            }
        )
        data_path = out / f"data/chunk-{chunk:03d}/file-{file:03d}.parquet"
        data_path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(table, data_path)
        row: dict[str, Any] = {
            "episode_index": ep,
            "tasks": [prompts[ep]],
            "length": n,
            "data/chunk_index": chunk,
            "data/file_index": file,
            "dataset_from_index": index0,
            "dataset_to_index": index0 + n,
            "meta/episodes/chunk_index": 0,
            "meta/episodes/file_index": 0,
            "spd/episode_id": e.episode_id,
            "spd/scene": e.scene,
            "spd/task": e.task,
        }
        for k, key in enumerate(VIDEO_KEYS):
            _write_video(out / f"videos/{key}/chunk-{chunk:03d}/file-{file:03d}.mp4", images[:, k], cv2)
            row |= {
                f"videos/{key}/chunk_index": chunk,
                f"videos/{key}/file_index": file,
                f"videos/{key}/from_timestamp": 0.0,
                f"videos/{key}/to_timestamp": n / FPS,
            }
        ep_rows.append(row)
        index0 += n
    meta = out / "meta"
    (meta / "episodes/chunk-000").mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.Table.from_pylist(ep_rows), meta / "episodes/chunk-000/file-000.parquet")
    _write_tasks(meta / "tasks.parquet", tasks, pa, pq)
    state, action = np.concatenate(all_state), np.concatenate(all_action)
    stats = {
        k: {
            "mean": v.mean(0).tolist(),
            "std": v.std(0).tolist(),
            "min": v.min(0).tolist(),
            "max": v.max(0).tolist(),
            "count": [len(v)],
        }
        for k, v in (("observation.state", state), ("action", action))
    }
    (meta / "stats.json").write_text(json.dumps(stats, indent=1))
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": ROBOT_TYPE,
        "total_episodes": len(entries),
        "total_frames": index0,
        "total_tasks": len(tasks),
        "chunks_size": CHUNKS_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": FPS,
        "splits": {"train": f"0:{len(entries)}"},
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": _features(),
        "spd/frames_made": frames_made,
    }
    (meta / "info.json").write_text(json.dumps(info, indent=4))
    return info


def _prompt_of(f: h5py.File, e: EpisodeEntry) -> str:
    """The episode's natural-language prompt: the training file's `prompt` attribute (files written before
    it existed: from their task sample, else the task name)."""
    if "prompt" in f.attrs:
        return str(f.attrs["prompt"])
    sample = json.loads(f.attrs["task_sample_json"]) if "task_sample_json" in f.attrs else None
    return task_prompt(e.task, sample) or e.task or "default"


def _write_tasks(path: Path, tasks: list[str], pa, pq) -> None:
    """tasks.parquet as pandas writes it: the task string is the (named) index, `task_index` the column."""
    schema = pa.schema(
        [pa.field("task_index", pa.int64()), pa.field("task", pa.string())],
        metadata={
            b"pandas": json.dumps(
                {
                    "index_columns": ["task"],
                    "column_indexes": [],
                    "columns": [
                        {
                            "name": "task_index",
                            "field_name": "task_index",
                            "pandas_type": "int64",
                            "numpy_type": "int64",
                            "metadata": None,
                        },
                        {
                            "name": "task",
                            "field_name": "task",
                            "pandas_type": "unicode",
                            "numpy_type": "object",
                            "metadata": None,
                        },
                    ],
                    "creator": {"library": "pyarrow", "version": pa.__version__},
                    "pandas_version": "2.2.0",
                }
            ).encode()
        },
    )
    pq.write_table(pa.table({"task_index": list(range(len(tasks))), "task": tasks}, schema=schema), path)


def import_lerobot(src: str | os.PathLike, dataset: str | os.PathLike) -> list[str]:
    """Import a LeRobot v3.0 dataset of this robot (robot_type and joint names must match) into the training
    format at `dataset` (images at every step, no masks); returns the new episode ids."""
    _pa, pq, cv2 = _deps()
    src, root = Path(src), Path(dataset)
    info_path = src / "meta/info.json"
    if not info_path.is_file():
        raise DatasetError(f"{src}: no meta/info.json (not a LeRobot dataset)")
    info = json.loads(info_path.read_text())
    if info.get("codebase_version") != CODEBASE_VERSION:
        raise DatasetError(
            f"{info_path}: LeRobot codebase_version {info.get('codebase_version')!r}, this reads {CODEBASE_VERSION!r}"
        )
    if info.get("robot_type") != ROBOT_TYPE:
        raise DatasetError(f"{info_path}: robot_type {info.get('robot_type')!r} is not {ROBOT_TYPE!r}")
    feats = info["features"]
    for key in ("observation.state", "action"):
        if feats.get(key, {}).get("names") != list(JOINT_NAMES):
            raise DatasetError(f"{info_path}: {key} joint names differ from spd_sim.joints.JOINT_NAMES")
    if info.get("fps") != FPS:
        raise DatasetError(f"{info_path}: fps {info.get('fps')} is not the training grid's {FPS}")
    episodes = pq.read_table(src / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    (root / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
    from spd_data._schema import TRAINING_SCHEMA, TRAINING_SCHEMA_VERSION

    ids = []
    for ep in episodes:
        data = pq.read_table(
            src
            / info["data_path"].format(chunk_index=ep["data/chunk_index"], file_index=ep["data/file_index"])
        ).to_pydict()
        sel = np.asarray(data["episode_index"]) == ep["episode_index"]
        state = np.asarray(data["observation.state"], np.float32)[sel]
        action = np.asarray(data["action"], np.float32)[sel]
        ts = np.asarray(data["timestamp"], np.float64)[sel]
        n = len(state)
        images = np.zeros((n, len(CAMERA_NAMES), *IMAGE_HW, 3), np.uint8)
        for k, key in enumerate(VIDEO_KEYS):
            vpath = src / info["video_path"].format(
                video_key=key,
                chunk_index=ep[f"videos/{key}/chunk_index"],
                file_index=ep[f"videos/{key}/file_index"],
            )
            cap = cv2.VideoCapture(str(vpath))
            cap.set(cv2.CAP_PROP_POS_MSEC, float(ep[f"videos/{key}/from_timestamp"]) * 1000)
            for i in range(n):
                ok, frame = cap.read()
                if not ok:
                    raise DatasetError(f"{vpath}: ends after {i} of {n} frames")
                if frame.shape[:2] != IMAGE_HW:
                    frame = cv2.resize(frame, IMAGE_HW[::-1], interpolation=cv2.INTER_AREA)
                images[i, k] = frame[..., ::-1]
            cap.release()
        eid = str(ep.get("spd/episode_id") or f"lerobot_{src.name}_{ep['episode_index']:06d}")
        path = root / EPISODES_DIR / f"{eid}.h5"
        if path.exists():
            raise DatasetError(f"{path}: exists already; not overwritten")
        tmp = path.with_suffix(".h5.partial")
        with h5py.File(tmp, "w") as f:
            a = f.attrs
            a["schema"], a["schema_version"] = TRAINING_SCHEMA, TRAINING_SCHEMA_VERSION
            a["episode_id"], a["scene"] = eid, str(ep.get("spd/scene") or "")
            a["task"], a["prompt"] = str(ep.get("spd/task") or ep["tasks"][0]), str(ep["tasks"][0])
            a["source_kind"], a["source_episode_id"] = "lerobot", eid
            a["source_path"] = relative_source_path(root, src)
            a["source_span"] = np.array([0, n], np.int64)
            a["image_stride"] = 1
            a["cameras"] = json.dumps(list(CAMERA_NAMES))
            a["instances_json"] = json.dumps({"names": ["background"], "kinds": ["background"]})
            f["t_ns"] = np.round(ts * 1e9).astype(np.int64)
            f.create_dataset("proprio", data=state, chunks=(min(256, n), NUM_JOINTS), compression="lzf")
            f.create_dataset("actions", data=action, chunks=(min(256, n), NUM_JOINTS), compression="lzf")
            h, w = IMAGE_HW
            f.create_dataset(
                "images",
                data=images,
                chunks=(1, len(CAMERA_NAMES), h, w, 3),
                compression="gzip",
                compression_opts=1,
            )
            f["rendered"] = np.ones(n, bool)
        os.replace(tmp, path)
        ids.append(eid)
    rebuild_index(root)
    return ids


def main(argv: list[str] | None = None) -> int:
    """`spd data export DATASET OUT --format lerobot` / `--import SRC`."""
    import argparse

    p = argparse.ArgumentParser(
        prog="spd data export", description="LeRobot v3.0 export (and import with --import)"
    )
    p.add_argument("dataset", help="training dataset folder")
    p.add_argument("out", nargs="?", help="LeRobot dataset folder to write")
    p.add_argument("--format", choices=("lerobot",), default="lerobot")
    p.add_argument("--import", dest="import_src", help="import this LeRobot dataset into DATASET instead")
    p.add_argument("--overwrite", action="store_true")
    p.add_argument(
        "--backend",
        choices=("cpu", "warp"),
        default="cpu",
        help="renderer of the sim frames the dataset lacks",
    )
    a = p.parse_args(argv)
    if a.import_src:
        ids = import_lerobot(a.import_src, a.dataset)
        print(f"imported {len(ids)} episodes into {a.dataset}")
        return 0
    if not a.out:
        p.error("OUT is required for export")
    info = export_lerobot(a.dataset, a.out, overwrite=a.overwrite, backend=a.backend)
    made = info["spd/frames_made"]
    print(
        f"exported {info['total_episodes']} episodes, {info['total_frames']} steps at {FPS} fps -> {a.out}"
        + (
            f" ({made} camera frames rendered/decoded for the steps the dataset stores no image of)"
            if made
            else ""
        )
    )
    return 0
