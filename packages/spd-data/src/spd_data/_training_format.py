"""The training format: a folder of per-episode chunked HDF5 files on the 30 Hz grid, plus an index.

One concept, the training dataset on disk: writing it from source episodes (`build_training_dataset`:
validate, resample, contact-cut, write), its image store (`create_image_store`, `write_images`,
`read_images`: codecs gzip / jpeg / raw) and its index (`rebuild_index`, `read_index`). Filling the sim
episodes' images is rendering (`render_dataset` in `_render.py`); it only writes through the image store
here.

Layout (`spd.training` v1):

    <dataset>/index.json        episodes in order: id, file, n_steps, scene, task, source, rendered; the
                                loader reads only this and the files it names (`rebuild_index` writes it)
    <dataset>/stats.json        normalisation statistics of proprio and actions over every step
    <dataset>/episodes/<id>.h5  one training episode (a contact-cut span of one source episode):
        attrs    schema, schema_version, episode_id, scene, task, prompt (the task's natural-language
                 instruction: spd-sim's registry for the sample, or episode.json's "prompt"), source_kind, source_path (relative to
                 the dataset root, POSIX separators; `source_file` resolves it), source_span ([start,
                 stop) steps of the source grid), image_stride, cameras, instances_json; sim: task_sample_json
                 (the episode's whole task sample: scene, task, seed and every randomised value) and seed
        t_ns     (T,) int64 grid times [ns]                                attrs units="ns"
        proprio  (T, 56) float32 measured joint positions [rad]          chunks (256, 56), lzf
        actions  (T, 56) float32 commanded joint positions [rad]         chunks (256, 56), lzf
                 (both: attrs units="rad", joint_names = the 56 names of spd_sim.joints.JOINT_NAMES)
        contact  (T, 2) bool per hand (sim) / absent (real)
        source_index/<name> (T,) int64: sim "tick" rows / real per-camera frame indices
        frame_age_ns/<camera> (T,) int64 (real): age of the held frame at each step [ns]
        frame_stale/<camera>  (T,) bool (real): that age exceeds attrs limit_ns (1.5 camera periods)
        images   (I, K, 168, 224, 3) uint8, I = ceil(T / image_stride): image i is step i * image_stride;
                 chunks of one image step (all K cameras), gzip level 1
        masks    (I, K, 168, 224) int16 instance ids, same chunks, gzip level 1 (sim only)
        rendered (I,) bool: which image steps hold pixels (the resume point of `render_dataset`)

Why: HDF5 is already the episode format (h5py in the core, no new dependency); one file per episode keeps
editing (delete/split/merge) to file operations plus an index rewrite; a chunk of one image step is the
unit a 256-step window reads (every 8th step), so a window reads exactly its 32 image steps and no more,
and per-chunk gzip-1 stays cheap to decode in loader workers. Low-dim data is read as one 256-step chunk.
Sizes per hour and the 75 h scaling are measured by `spd bench data` and written in README.md.

Writes are crash-safe: an episode is written as `<id>.h5.partial` and renamed when whole; a build or render
that stopped resumes by skipping whole files / rendered image steps.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from spd_data._contact_cuts import ContactCutConfig, kept_spans
from spd_data._errors import (
    DatasetError,
    EpisodeFormatError,
    InvalidConfigError,
    MissingDependencyError,
    SpdDataError,
)
from spd_data._resample import GridEpisode, grid_real_episode, grid_sim_episode
from spd_data._schema import TRAINING_SCHEMA, TRAINING_SCHEMA_VERSION, check_version, write_joint_attrs
from spd_data._validate import InvalidEpisode, episode_kind, find_episodes
from spd_sim import CAMERA_NAMES, D405
from spd_sim.joints import NUM_JOINTS
from spd_sim.rates import TRAIN_HZ

INDEX_JSON = "index.json"
STATS_JSON = "stats.json"
EPISODES_DIR = "episodes"
IMAGE_HW = (D405.height_px, D405.width_px)
"""Stored image (height, width) [px]: spd-sim's camera (`spd_sim.D405`), 168 x 224."""


@dataclasses.dataclass(frozen=True)
class TrainingFormatConfig:
    image_stride: int = 1
    """Store images every this many grid steps. 1 = every step (windows may start anywhere); 8 = only the
    steps a window aligned to 8 uses (1/8 of the storage and rendering; windows then start at multiples of 8)."""
    lowdim_chunk_steps: int = 256
    image_codec: str = "gzip"
    """"gzip": lossless, core only (h5py's gzip, level `image_gzip_level`); "jpeg": `jpeg_quality` JPEG per
    camera image (needs OpenCV), ~5x smaller than gzip; "raw": uncompressed chunks, ~25x faster to read
    than gzip for 4x the bytes (README.md has the measured numbers)."""
    image_gzip_level: int = 1
    jpeg_quality: int = 90
    cuts: ContactCutConfig = ContactCutConfig()
    cameras: tuple[str, ...] = CAMERA_NAMES


@dataclasses.dataclass
class BuildReport:
    written: list[str]
    """Training episode ids written in this call."""
    kept: list[str]
    """Already complete from an earlier (stopped) build: left as they were."""
    invalid: list[InvalidEpisode]
    """Source episodes skipped, with the reason (naming the file)."""
    cut_steps: int
    """Grid steps removed by contact cuts."""


def _atomic_write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True))
    os.replace(tmp, path)


def _grid_episode(path: Path) -> tuple[GridEpisode, Any]:
    if episode_kind(path) == "sim":
        from spd_data._sim_episode import read_sim_episode

        ep = read_sim_episode(path)
        return grid_sim_episode(ep), ep
    from spd_data._real_episode import read_real_episode

    ep = read_real_episode(path)
    return grid_real_episode(ep), ep


def _decode_frames(jpegs: list[np.ndarray], idx: np.ndarray, path: Path) -> np.ndarray:
    try:
        import cv2
    except ImportError as e:
        raise MissingDependencyError("cv2", "jpeg", "decoding real camera JPEG frames") from e
    h, w = IMAGE_HW
    out = np.empty((len(idx), h, w, 3), np.uint8)
    for j, i in enumerate(idx):
        img = cv2.imdecode(jpegs[int(i)], cv2.IMREAD_COLOR)
        if img is None:
            raise EpisodeFormatError(path, f"camera frame {int(i)} is not a decodable JPEG")
        if img.shape[:2] != (h, w):
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        out[j] = img[..., ::-1]  # BGR -> RGB
    return out


def create_image_store(f: h5py.File, n_img: int, n_cam: int, config: TrainingFormatConfig) -> None:
    """The `images` dataset: (I, K, H, W, 3) uint8 gzip chunks of one image step, or (I, K) vlen JPEG bytes."""
    h, w = IMAGE_HW
    if config.image_codec in ("gzip", "raw"):
        gz = config.image_codec == "gzip"
        ds = f.create_dataset(
            "images",
            shape=(n_img, n_cam, h, w, 3),
            dtype=np.uint8,
            chunks=(1, n_cam, h, w, 3),
            compression="gzip" if gz else None,
            compression_opts=config.image_gzip_level if gz else None,
        )
    elif config.image_codec == "jpeg":
        _cv2("JPEG image storage")
        ds = f.create_dataset(
            "images",
            shape=(n_img, n_cam),
            dtype=h5py.vlen_dtype(np.uint8),
            chunks=(max(1, min(64, n_img)), n_cam),
        )
        ds.attrs["jpeg_quality"] = config.jpeg_quality
    else:
        raise InvalidConfigError(f"unknown image codec {config.image_codec!r}; valid codecs: gzip, jpeg, raw")
    ds.attrs["codec"] = config.image_codec
    ds.attrs["hw"] = np.array(IMAGE_HW)


def _cv2(purpose: str):
    try:
        import cv2
    except ImportError as e:
        raise MissingDependencyError("cv2", "jpeg", purpose) from e
    cv2.setNumThreads(1)  # loader workers are the parallelism; OpenCV's own threads only contend
    return cv2


def image_codec(f: h5py.File) -> str:
    return str(f["images"].attrs.get("codec", "gzip"))


def write_images(f: h5py.File, i: int, rgb: np.ndarray) -> None:
    """Store image step i: rgb (K, H, W, 3) uint8."""
    ds = f["images"]
    if image_codec(f) in ("gzip", "raw"):
        ds[i] = rgb
        return
    cv2 = _cv2("JPEG image storage")
    q = [cv2.IMWRITE_JPEG_QUALITY, int(ds.attrs["jpeg_quality"])]
    for k in range(rgb.shape[0]):
        _, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[k][..., ::-1]), q)
        ds[i, k] = buf.reshape(-1)


def read_images(f: h5py.File, i: int) -> np.ndarray:
    """Image step i as (K, H, W, 3) uint8 RGB."""
    ds = f["images"]
    if image_codec(f) in ("gzip", "raw"):
        return ds[i]
    cv2 = _cv2("JPEG image decoding")
    row = ds[i]
    h, w = (int(x) for x in ds.attrs["hw"])
    out = np.empty((len(row), h, w, 3), np.uint8)
    for k, buf in enumerate(row):
        out[k] = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]
    return out


def write_training_episode(
    out_dir: Path,
    grid: GridEpisode,
    span: tuple[int, int],
    episode_id: str,
    config: TrainingFormatConfig,
    source: Any = None,
    instances: dict[str, Any] | None = None,
) -> Path:
    """Write steps [span) of `grid` as one training episode file (atomically); returns its path."""
    g = grid.slice(span[0], span[1], episode_id)
    final = out_dir / EPISODES_DIR / f"{episode_id}.h5"
    tmp = final.with_suffix(".h5.partial")
    tmp.parent.mkdir(parents=True, exist_ok=True)
    if tmp.exists():
        tmp.unlink()  # a partial file of a stopped build: rewritten from its source
    T, K = g.n_steps, len(config.cameras)
    n_img = -(-T // config.image_stride)
    h, w = IMAGE_HW
    with h5py.File(tmp, "w") as f:
        a = f.attrs
        a["schema"] = TRAINING_SCHEMA
        a["schema_version"] = TRAINING_SCHEMA_VERSION
        a["episode_id"] = episode_id
        a["scene"], a["task"] = g.scene, g.task
        a["source_kind"], a["source_path"] = g.source_kind, relative_source_path(out_dir, g.source_path)
        a["source_episode_id"] = grid.episode_id
        a["prompt"] = task_prompt(g.task, g.task_sample) or g.prompt or g.task
        if g.task_sample is not None:
            a["task_sample_json"] = json.dumps(g.task_sample, sort_keys=True)
            if "seed" in g.task_sample:
                a["seed"] = int(g.task_sample["seed"])
        a["source_span"] = np.array(span, np.int64)
        a["image_stride"] = config.image_stride
        a["cameras"] = json.dumps(list(config.cameras))
        a["instances_json"] = json.dumps(instances or {"names": ["background"], "kinds": ["background"]})
        chunk = (min(config.lowdim_chunk_steps, T), NUM_JOINTS)
        f.create_dataset("t_ns", data=g.t_ns.astype(np.int64)).attrs["units"] = "ns"
        for name, values in (("proprio", g.q_rad), ("actions", g.command)):
            ds = f.create_dataset(name, data=values.astype(np.float32), chunks=chunk, compression="lzf")
            write_joint_attrs(ds)
        if g.contact is not None:
            f.create_dataset("contact", data=g.contact).attrs["columns"] = ["left_hand", "right_hand"]
        for name, idx in g.source_index.items():
            f.create_dataset(f"source_index/{name}", data=idx.astype(np.int64))
        stale = g.frame_stale
        for cam, age in g.frame_age_ns.items():
            f.create_dataset(f"frame_age_ns/{cam}", data=age.astype(np.int64)).attrs["units"] = "ns"
            ds = f.create_dataset(f"frame_stale/{cam}", data=stale[cam])
            ds.attrs["limit_ns"] = int(g.frame_stale_limit_ns[cam])
        gz = {"compression": "gzip", "compression_opts": config.image_gzip_level}
        create_image_store(f, n_img, K, config)
        rendered = np.zeros(n_img, bool)
        if g.source_kind == "real":
            steps = np.arange(n_img) * config.image_stride
            frames = np.empty((n_img, K, h, w, 3), np.uint8)
            for k, cam in enumerate(config.cameras):
                stream = source.streams[f"cam_{cam}"]
                frames[:, k] = _decode_frames(
                    stream.data["jpeg"], g.source_index[cam][steps], Path(g.source_path)
                )  # g.source_path: the path the episode was read from (the file keeps it root-relative)
            for i in range(n_img):
                write_images(f, i, frames[i])
            rendered[:] = True
        else:
            f.create_dataset("masks", shape=(n_img, K, h, w), dtype=np.int16, chunks=(1, K, h, w), **gz)
        f.create_dataset("rendered", data=rendered, maxshape=(n_img,))
    os.replace(tmp, final)
    return final


def build_training_dataset(
    episodes: Iterable[str | os.PathLike] | str | os.PathLike,
    out_dir: str | os.PathLike,
    config: TrainingFormatConfig = TrainingFormatConfig(),
    *,
    progress: bool = False,
    instances_for: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> BuildReport:
    """Validate, resample, contact-cut and write every source episode; skip and report invalid ones.

    `episodes`: a root folder (searched with `find_episodes`) or a list of episode paths. Episodes already
    written whole by an earlier call are kept as they are (resume). Sim episodes get empty `images`/`masks`
    to be filled by `render_dataset`; real episodes get their decoded camera frames (needs OpenCV).
    `instances_for(task_sample)` may give the instance table (`InstanceMap.to_json()`) of a sim scene;
    `render_dataset` writes it in any case. Finishes with `rebuild_index`.
    """
    out = Path(out_dir)
    (out / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
    paths = (
        find_episodes(episodes) if isinstance(episodes, (str, os.PathLike)) else [Path(p) for p in episodes]
    )
    report = BuildReport([], [], [], 0)
    for n, path in enumerate(paths):
        if progress:
            sys.stderr.write(f"\rbuild: {n + 1}/{len(paths)} {path.name}   ")
        try:
            grid, source = _grid_episode(path)
        except SpdDataError as e:
            report.invalid.append(InvalidEpisode(path, str(e)))
            continue
        spans = kept_spans(grid.contact, config.cuts) if grid.contact is not None else [(0, grid.n_steps)]
        report.cut_steps += grid.n_steps - sum(b - a for a, b in spans)
        instances = (
            instances_for(source.task_sample) if (instances_for and grid.source_kind == "sim") else None
        )
        for s, span in enumerate(spans):
            eid = f"{grid.episode_id}_s{s}"
            if (out / EPISODES_DIR / f"{eid}.h5").exists():
                report.kept.append(eid)
                continue
            try:
                write_training_episode(out, grid, span, eid, config, source, instances)
            except SpdDataError as e:
                report.invalid.append(InvalidEpisode(path, str(e)))
                break
            report.written.append(eid)
    if progress:
        sys.stderr.write("\n")
    rebuild_index(out)
    return report


def task_prompt(task: str, task_sample: dict[str, Any] | None = None) -> str | None:
    """The natural-language prompt of `task` from spd-sim's task registry, for the sample's values (a
    prompt may depend on them); None when the registry has no such task."""
    from spd_sim import UnknownNameError, tasks

    try:
        t = tasks.get(task)
    except UnknownNameError:  # not a registry task (e.g. a real-robot task named in episode.json)
        return None
    values = (task_sample or {}).get("values", {})
    try:
        return t.prompt_for(values)
    except (KeyError, TypeError):  # a prompt of sample values, and no sample (real episodes)
        return None


def relative_source_path(dataset: str | os.PathLike, source: str | os.PathLike) -> str:
    """`source` (absolute, or relative to the current directory) relative to the dataset root, POSIX
    separators: what a training file stores, so that the dataset works from any working directory and moves
    together with its sources (a source on another drive stays absolute)."""
    src = Path(source).resolve()
    try:
        return Path(os.path.relpath(src, Path(dataset).resolve())).as_posix()
    except ValueError:  # another drive (Windows)
        return src.as_posix()


def source_file(dataset: str | os.PathLike, source_path: str) -> Path:
    """The source episode of a training file whose `source_path` attribute is `source_path`: resolved
    against the dataset root (absolute paths as they are)."""
    p = Path(source_path)
    return p if p.is_absolute() else Path(dataset) / p


@dataclasses.dataclass(frozen=True)
class EpisodeEntry:
    episode_id: str
    file: str
    n_steps: int
    scene: str
    task: str
    source_kind: str
    source_path: str
    """Relative to the dataset root (`source_file(root, source_path)` is the file)."""
    image_stride: int
    rendered: bool


def read_episode_entry(path: Path) -> EpisodeEntry:
    """Header of one training episode file (validated)."""
    try:
        with h5py.File(path, "r") as f:
            a = f.attrs
            if a.get("schema") != TRAINING_SCHEMA:
                raise EpisodeFormatError(path, f"schema is {a.get('schema')!r}, expected {TRAINING_SCHEMA!r}")
            check_version(str(path), TRAINING_SCHEMA, int(a["schema_version"]), TRAINING_SCHEMA_VERSION)
            return EpisodeEntry(
                episode_id=str(a["episode_id"]),
                file=f"{EPISODES_DIR}/{path.name}",
                n_steps=int(f["t_ns"].shape[0]),
                scene=str(a["scene"]),
                task=str(a["task"]),
                source_kind=str(a["source_kind"]),
                source_path=str(a["source_path"]),
                image_stride=int(a["image_stride"]),
                rendered=bool(np.all(f["rendered"][:])),
            )
    except (OSError, KeyError) as e:
        raise EpisodeFormatError(path, f"corrupt training episode: {e}") from e


def rebuild_index(dataset: str | os.PathLike) -> dict[str, Any]:
    """Rewrite `index.json` and `stats.json` from the whole episode files in `<dataset>/episodes/`.

    Touches nothing else: episode files are only read. Corrupt episode files are listed under "invalid"
    and left out of the index.
    """
    from spd_data._stats import compute_norm_stats

    root = Path(dataset)
    entries, invalid = [], []
    for p in sorted((root / EPISODES_DIR).glob("*.h5")):
        try:
            entries.append(read_episode_entry(p))
        except SpdDataError as e:
            invalid.append({"file": f"{EPISODES_DIR}/{p.name}", "error": str(e)})
    index = {
        "schema": TRAINING_SCHEMA,
        "schema_version": TRAINING_SCHEMA_VERSION,
        "hz": TRAIN_HZ,
        "cameras": list(CAMERA_NAMES),
        "image_hw": list(IMAGE_HW),
        "episodes": [dataclasses.asdict(e) for e in entries],
        "invalid": invalid,
    }
    _atomic_write_json(root / INDEX_JSON, index)
    _atomic_write_json(root / STATS_JSON, compute_norm_stats(root, entries).to_json())
    return index


def read_index(dataset: str | os.PathLike) -> tuple[list[EpisodeEntry], dict[str, Any]]:
    root = Path(dataset)
    path = root / INDEX_JSON
    if not path.is_file():
        raise DatasetError(f"{root}: no {INDEX_JSON} (not a training dataset, or run rebuild_index)")
    try:
        index = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"{path}: not valid JSON: {e}") from e
    check_version(str(path), TRAINING_SCHEMA, int(index.get("schema_version", -1)), TRAINING_SCHEMA_VERSION)
    return [EpisodeEntry(**e) for e in index["episodes"]], index


def task_scene_model(task_sample: dict[str, Any]):
    """The compiled scene MjModel of a logged task sample, rebuilt by spd-sim's task registry
    (`tasks.reconstruct`): `render_dataset`'s default `build_model` (states come from the episode rows)."""
    from spd_sim import tasks

    return tasks.reconstruct(task_sample).model
