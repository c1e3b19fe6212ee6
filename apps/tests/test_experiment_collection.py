"""`spd_apps.study_collection`: the attempts of several sets side by side keep what the serial run keeps
(the same attempts.json, the same episode files, the same results), whatever order the attempts end in."""

from __future__ import annotations

import dataclasses
import importlib
import json
import time
from pathlib import Path

import pytest

from spd_apps.study_collection import CollectJob, collect_in_processes
from spd_apps.study_plan import SCALES

SCALE = dataclasses.replace(SCALES["cpu"], attempts_factor=2.0)


@dataclasses.dataclass(frozen=True)
class StubJob(CollectJob):
    """Attempts without a simulator: seed s is kept unless s % `every` == 0 and takes a seed-dependent
    time (so attempts end out of seed order); a kept attempt writes its episode file."""

    every: int = 3

    def attempt(self, seed: int) -> dict:
        time.sleep((seed * 7 % 5) / 40)
        kept = seed % self.every != 0
        path = self.out_dir / f"{self.task}_seed{seed:04d}.h5"
        if kept:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            path.write_text(str(seed))
        return {
            "seed": seed,
            "success": kept,
            "kept": kept,
            "score": int(kept),
            "max_score": 1,
            "n_ticks": 60,
            "wall_s": 0.0,
            "path": str(path) if kept else None,
        }


@pytest.fixture
def stub_job(monkeypatch):
    """StubJob from this module under its plain name (spawned workers unpickle the jobs; pytest's
    importlib mode gives the module a name they cannot import; they inherit sys.path)."""
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    return importlib.import_module(Path(__file__).stem).StubJob


def _jobs(cls, root: Path) -> list:
    return [
        cls("a", 4, 0, root / "a", SCALE, None, root, every=3),  # 0, 3 fail: seeds 0..5, 4 kept
        cls("b", 3, 10, root / "b", SCALE, None, root, every=2),  # 10, 12, 14 fail: 10..15, the budget
        cls("c", 2, 20, root / "c", SCALE, None, root, every=1),  # all fail: the budget (4) ends it
    ]


def _state(root: Path) -> dict:
    return {
        d.name: (json.loads((d / "attempts.json").read_text()), sorted(p.name for p in d.glob("*.h5")))
        for d in sorted(root.iterdir())
        if d.is_dir()
    }


def test_parallel_sets_keep_the_serial_attempts_files_and_results(tmp_path, stub_job):
    serial_root, parallel_root = tmp_path / "serial", tmp_path / "parallel"
    serial = [job() for job in _jobs(stub_job, serial_root)]
    lines = []
    got = {j: r for j, r, _ in collect_in_processes(_jobs(stub_job, parallel_root), 6, log=lines.append)}
    parallel = [got[j] for j in range(3)]

    def same(result):
        return {**result, "command": result["command"].replace(str(parallel_root), "ROOT")}

    assert [same(r) for r in parallel] == [same(r) for r in serial]
    assert [r["kept"] for r in serial] == [4, 3, 0] and [r["attempts"] for r in serial] == [6, 6, 4]
    assert _state(parallel_root) == _state(serial_root)  # attempts run ahead of the rule left nothing behind
    assert all(line.endswith("beyond the serial stopping point, discarded") for line in lines)


def test_a_rerun_forgets_files_of_attempts_that_were_never_logged(tmp_path, stub_job):
    (job,) = _jobs(stub_job, tmp_path)[:1]
    job.out_dir.mkdir(parents=True)
    (job.out_dir / "a_seed0007.h5").write_text("an attempt that was running when the run stopped")
    job.log_path.write_text(json.dumps([job.attempt(0), job.attempt(1)]))
    result = job()
    assert result["attempts"] == 6 and result["kept"] == 4 and result["seeds"] == [0, 5]
    assert sorted(p.name for p in job.out_dir.glob("*.h5")) == [f"a_seed{s:04d}.h5" for s in (1, 2, 4, 5)]


def _raise_here():
    raise IndexError("index 327 is out of bounds for axis 0 with size 301")


def test_raised_at_names_the_innermost_frame_of_a_local_error():
    from spd_apps.cmd_experiment import raised_at

    try:
        try:
            _raise_here()
        except IndexError as e:
            raise RuntimeError("stage data-pretrain failed") from e
    except RuntimeError as e:
        where = raised_at(e)
    assert where.startswith(f"{__file__}:") and where.endswith(" in _raise_here")
    line = int(where.rsplit(":", 1)[1].split()[0])
    assert "raise IndexError" in Path(__file__).read_text().splitlines()[line - 1]


def test_raised_at_names_the_worker_frame_of_an_error_from_a_process_pool():
    import json
    import multiprocessing as mp

    from spd_apps.cmd_experiment import raised_at

    with mp.get_context("spawn").Pool(1) as pool, pytest.raises(json.JSONDecodeError) as info:
        pool.map(json.loads, ["{"])
    where = raised_at(info.value)
    assert "json" in where and "decoder.py:" in where and "pool.py" not in where
