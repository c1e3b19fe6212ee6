"""Dataset editing: delete, split and merge training episodes; the index is rebuilt and nothing else touched.

* `delete_episodes(dataset, ids)`: removes those episode files (an explicit command: nothing is deleted
  otherwise), then rebuilds the index.
* `split_episode(dataset, id, at_step)`: writes `<id>_a` (steps [0, at)) and `<id>_b` ([at, T)) with every
  dataset sliced (images/masks at the image stride; `at_step` must be a multiple of it), then removes
  the original file and rebuilds the index.
* `merge_datasets(out, inputs)`: copies every episode file of the input datasets into `out` (ids must be
  unique across them), then rebuilds the index of `out`; the inputs are only read.
Other episode files are never opened for writing.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import h5py
import numpy as np

from spd_data._errors import DatasetError, InvalidConfigError
from spd_data._training_format import (
    EPISODES_DIR,
    read_index,
    rebuild_index,
    relative_source_path,
    source_file,
)


def _episode_path(root: Path, episode_id: str) -> Path:
    entries, _ = read_index(root)
    for e in entries:
        if e.episode_id == episode_id:
            return root / e.file
    ids = [e.episode_id for e in entries]
    raise InvalidConfigError(
        f"{root}: no episode {episode_id!r}; episodes: {', '.join(ids[:20])}{' ...' if len(ids) > 20 else ''}"
    )


def delete_episodes(dataset: str | os.PathLike, episode_ids: list[str]) -> list[str]:
    """Delete the named episodes' files and rebuild the index; returns the ids deleted."""
    root = Path(dataset)
    paths = [_episode_path(root, i) for i in episode_ids]  # all must exist before anything is deleted
    for p in paths:
        p.unlink()
    rebuild_index(root)
    return list(episode_ids)


def _copy_slice(src: h5py.File, dst: h5py.File, step_slice: slice, image_slice: slice) -> None:
    def visit(name: str, obj) -> None:
        if not isinstance(obj, h5py.Dataset):
            return
        if name in ("images", "masks", "rendered"):
            data = obj[image_slice]
        else:
            data = obj[step_slice]
        kw = {"dtype": obj.dtype}
        if obj.chunks is not None and data.shape[0] > 0:
            kw |= {
                "chunks": (min(obj.chunks[0], data.shape[0]), *obj.chunks[1:]),
                "compression": obj.compression,
                "compression_opts": obj.compression_opts,
            }
        out = dst.create_dataset(name, data=data, **kw)
        for k, v in obj.attrs.items():
            out.attrs[k] = v

    src.visititems(visit)
    for k, v in src.attrs.items():
        dst.attrs[k] = v


def split_episode(dataset: str | os.PathLike, episode_id: str, at_step: int) -> tuple[str, str]:
    """Split one episode at grid step `at_step` into `<id>_a` and `<id>_b`; returns the new ids."""
    root = Path(dataset)
    path = _episode_path(root, episode_id)
    ids = (f"{episode_id}_a", f"{episode_id}_b")
    with h5py.File(path, "r") as f:
        n = f["t_ns"].shape[0]
        stride = int(f.attrs["image_stride"])
        if not 0 < at_step < n:
            raise InvalidConfigError(f"{path}: split step {at_step} outside (0, {n})")
        if at_step % stride:
            raise InvalidConfigError(
                f"{path}: split step {at_step} is not a multiple of the image stride {stride}"
            )
        span0 = f.attrs["source_span"]
        for new_id, steps in zip(ids, (slice(0, at_step), slice(at_step, n))):
            out = root / EPISODES_DIR / f"{new_id}.h5"
            if out.exists():
                raise DatasetError(f"{out}: exists already; not overwritten")
            tmp = out.with_suffix(".h5.partial")
            with h5py.File(tmp, "w") as g:
                _copy_slice(f, g, steps, slice(steps.start // stride, -(-steps.stop // stride)))
                g.attrs["episode_id"] = new_id
                g.attrs["source_span"] = np.array([span0[0] + steps.start, span0[0] + steps.stop], np.int64)
            os.replace(tmp, out)
    path.unlink()
    rebuild_index(root)
    return ids


def merge_datasets(out: str | os.PathLike, inputs: list[str | os.PathLike]) -> int:
    """Copy the episodes of `inputs` into `out` (created if needed) and rebuild its index; returns count."""
    out = Path(out)
    (out / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
    existing = {p.stem for p in (out / EPISODES_DIR).glob("*.h5")}
    plan: list[tuple[Path, Path]] = []
    for ds in inputs:
        entries, _ = read_index(ds)
        for e in entries:
            if e.episode_id in existing:
                raise DatasetError(
                    f"{Path(ds) / e.file}: episode id {e.episode_id!r} exists in the merge already"
                )
            existing.add(e.episode_id)
            source = relative_source_path(out, source_file(ds, e.source_path))
            plan.append((Path(ds) / e.file, out / EPISODES_DIR / f"{e.episode_id}.h5", source))
    for src, dst, source in plan:
        tmp = dst.with_suffix(".h5.partial")
        shutil.copyfile(src, tmp)
        with h5py.File(tmp, "r+") as f:  # the source path is relative to the dataset root: rebase it
            f.attrs["source_path"] = source
        os.replace(tmp, dst)
    rebuild_index(out)
    return len(plan)


def main(argv: list[str] | None = None) -> int:
    """`spd data edit DATASET delete ID... | split ID STEP | merge OUT DATASET...`."""
    import argparse

    p = argparse.ArgumentParser(prog="spd data edit", description="delete / split / merge episodes")
    sub = p.add_subparsers(dest="op", required=True)
    d = sub.add_parser("delete", help="delete episodes (their files) and rebuild the index")
    d.add_argument("dataset")
    d.add_argument("ids", nargs="+")
    s = sub.add_parser("split", help="split one episode at a grid step")
    s.add_argument("dataset")
    s.add_argument("id")
    s.add_argument("step", type=int)
    m = sub.add_parser("merge", help="copy the episodes of datasets into OUT")
    m.add_argument("out")
    m.add_argument("inputs", nargs="+")
    sub.add_parser("reindex", help="rebuild index.json and stats.json").add_argument("dataset")
    a = p.parse_args(argv)
    if a.op == "delete":
        print(f"deleted {len(delete_episodes(a.dataset, a.ids))} episodes")
    elif a.op == "split":
        print("split into " + ", ".join(split_episode(a.dataset, a.id, a.step)))
    elif a.op == "merge":
        print(f"merged {merge_datasets(a.out, a.inputs)} episodes into {a.out}")
    else:
        rebuild_index(a.dataset)
        print(f"rebuilt the index of {a.dataset}")
    return 0
