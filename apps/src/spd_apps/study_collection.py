"""The study's scripted collection: one set (a task, N kept episodes from a first seed) per stage, and all
sets' attempts side by side over `workers` processes with the kept episodes of the serial run.

    job = CollectJob("mugs_hang_mug", wanted=4, first_seed=0, out_dir=out / "episodes/pretrain/mugs_hang_mug",
                     scale=scale, scene_config=None, root=out)
    result = job()                                            serial: attempts from first_seed, in order
    for j, result, wall_s in collect_in_processes([job_a, job_b], workers=16, labels=[...]): ...

Serial rule (`CollectJob.__call__`): attempt seeds first_seed, first_seed + 1, ... until `wanted` are kept
or `budget` attempts are spent; OUT_DIR/attempts.json logs each attempt, so an interrupted set goes on where
it stopped. `collect_in_processes` hands single attempts of every unfinished set to a process pool,
ahead of the serial order (a set gets as many attempts in flight as it still needs at its observed success
rate), and commits them to attempts.json in seed order by the same rule: a set ends where the serial run
would have ended, attempts finished beyond that point are discarded (their files removed), so its kept
seeds, attempts.json and result equal the serial run's. Cores stay busy until the last set ends, instead
of waiting for the set with most attempts (as one process per set would). Progress lines (one per
committed attempt) and the sets' ends come from the parent.
"""

from __future__ import annotations

import dataclasses
import json
import math
import multiprocessing as mp
import shlex
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from spd_apps.study_plan import rel_to, scene_flags

PRIOR_SUCCESS = 0.5
"""Success rate assumed for a set before its first attempts finish (how far ahead it is scheduled)."""


@dataclasses.dataclass(frozen=True)
class CollectJob:
    """One set: `wanted` kept scripted episodes of `task` from `first_seed`, in `out_dir` (a callable stage
    body; it pickles). `scene_config` None: the source domain. Paths in the result are relative to `root`."""

    task: str
    wanted: int
    first_seed: int
    out_dir: Path
    scale: Any
    """The study's `StudyScale` (keep_failed, attempts_factor, script_cap_s)."""
    scene_config: Any
    root: Path

    @property
    def budget(self) -> int:
        """Attempts at most: `attempts_factor` x wanted (at least wanted)."""
        return max(self.wanted, math.ceil(self.scale.attempts_factor * self.wanted))

    @property
    def log_path(self) -> Path:
        return self.out_dir / "attempts.json"

    def logged(self) -> list[dict]:
        """The attempts logged so far (seeds first_seed, first_seed + 1, ... in order)."""
        return json.loads(self.log_path.read_text()) if self.log_path.exists() else []

    def wants_more(self, attempts: list[dict]) -> bool:
        """The serial rule: another attempt follows `attempts`."""
        return sum(a["kept"] for a in attempts) < self.wanted and len(attempts) < self.budget

    def attempt(self, seed: int) -> dict:
        """One scripted attempt; its log record (with `path`: the kept episode file, else None)."""
        from spd_vr import run_scripted_episode

        self.out_dir.mkdir(parents=True, exist_ok=True)
        kwargs = {} if self.scene_config is None else {"scene_config": self.scene_config}
        r = run_scripted_episode(
            self.task,
            seed,
            self.out_dir,
            keep_failed=self.scale.keep_failed,
            max_duration_s=self.scale.script_cap_s,
            **kwargs,
        )
        kept = bool(r.path) and Path(r.path).exists()
        return {
            "seed": seed,
            "success": bool(r.success),
            "kept": kept,
            "score": r.score,
            "max_score": r.max_score,
            "n_ticks": r.n_ticks,
            "wall_s": r.wall_s,
            "path": r.path if kept else None,
        }

    def commit(self, attempts: list[dict], record: dict) -> None:
        """Append `record` to the log (without its path: the folder may move) and print its line."""
        attempts.append({k: v for k, v in record.items() if k != "path"})
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.log_path.write_text(json.dumps(attempts, indent=1))
        print(
            f"      {self.task} seed {record['seed']}: score {record['score']}/{record['max_score']} "
            f"{'kept' if record['kept'] else 'discarded'} ({record['wall_s']:.1f} s)",
            flush=True,
        )

    def resume(self) -> list[dict]:
        """The logged attempts, with every episode file of the folder that no kept attempt of the log names
        removed (attempts that were running when a run stopped: the rerun redoes them if the rule asks)."""
        attempts = self.logged()
        kept = {a["seed"] for a in attempts if a["kept"]}
        for path in self.out_dir.glob(f"{self.task}_seed*.h5"):
            seed = path.stem.rpartition("_seed")[2]
            if not (seed.isdigit() and int(seed) in kept):
                path.unlink()
        return attempts

    def __call__(self) -> dict:
        attempts = self.resume()
        while self.wants_more(attempts):
            self.commit(attempts, self.attempt(self.first_seed + len(attempts)))
        return self.result(attempts)

    def result(self, attempts: list[dict]) -> dict:
        """The stage result of the finished set."""
        kept = sum(a["kept"] for a in attempts)
        if kept < self.wanted:
            print(
                f"      {self.task}: {kept} of {self.wanted} episodes kept after {len(attempts)} attempts",
                flush=True,
            )
        return {
            "task": self.task,
            "attempts": len(attempts),
            "successes": sum(a["success"] for a in attempts),
            "kept": kept,
            "seeds": [attempts[0]["seed"], attempts[-1]["seed"]] if attempts else [],
            "sim_s": sum(a["n_ticks"] for a in attempts) / 60.0,
            "attempt_wall_s": sum(a["wall_s"] for a in attempts),
            "command": shlex.join(
                ["spd", "script", "--task", self.task, "--episodes", str(len(attempts))]
                + ["--seed", str(self.first_seed), "--out", rel_to(self.out_dir, self.root)]
                + (["--keep-failures"] if self.scale.keep_failed else [])
                + ([] if self.scene_config is None else scene_flags(self.scene_config))
            ),
        }


def _attempt(job: CollectJob, seed: int) -> dict:
    return job.attempt(seed)


@dataclasses.dataclass
class _SetState:
    job: CollectJob
    attempts: list[dict]
    """Committed, in seed order."""
    finished: dict[int, dict] = dataclasses.field(default_factory=dict)
    """Done but not committed yet (a smaller seed is still running): seed -> record."""
    in_flight: int = 0
    next_seed: int = 0
    started_s: float | None = None
    ended: bool = False

    def expected_more(self) -> float:
        """Attempts this set is still expected to need beyond those in flight (at its success rate)."""
        seen = self.attempts + list(self.finished.values())
        kept = sum(a["kept"] for a in seen)
        rate = (sum(a["kept"] for a in seen) + PRIOR_SUCCESS) / (len(seen) + 1)
        unsubmitted = self.job.first_seed + self.job.budget - self.next_seed
        return min((self.job.wanted - kept) / max(rate, 0.05) - self.in_flight, unsubmitted)


def collect_in_processes(
    jobs: list[CollectJob],
    workers: int,
    *,
    labels: list[str] | None = None,
    log: Callable[[str], None] = print,
    on_start: Callable[[int], None] | None = None,
) -> Iterator[tuple[int, dict, float]]:
    """The sets `jobs` with their attempts side by side in `workers` spawned processes (module docstring);
    yields (index, result, wall s from its first attempt to its end) as each set ends. Same interface as
    `spd_apps.process_pool.run_in_processes` (`StageRunner.run_all(..., run=collect_in_processes)`); with
    `workers` 1 the sets run serially in this process."""
    if workers <= 1:
        for j, job in enumerate(jobs):
            if on_start is not None:
                on_start(j)
            t0 = time.perf_counter()
            yield j, job(), time.perf_counter() - t0
        return
    sets = []
    for job in jobs:
        attempts = job.resume()
        sets.append(_SetState(job, attempts, next_seed=job.first_seed + len(attempts)))
    for j in range(len(jobs)):
        if on_start is not None:
            on_start(j)
    t0 = time.perf_counter()
    ended_now = [j for j, s in enumerate(sets) if not s.job.wants_more(s.attempts)]
    for j in ended_now:
        sets[j].ended = True
        yield j, sets[j].job.result(sets[j].attempts), 0.0
    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
        running: dict[Future, tuple[int, int]] = {}

        def fill() -> None:
            while len(running) < workers:
                open_sets = [j for j, s in enumerate(sets) if not s.ended and s.expected_more() > 0]
                if not open_sets:
                    return
                j = max(open_sets, key=lambda k: sets[k].expected_more())
                s = sets[j]
                if s.started_s is None:
                    s.started_s = time.perf_counter()
                running[pool.submit(_attempt, s.job, s.next_seed)] = (j, s.next_seed)
                s.next_seed += 1
                s.in_flight += 1

        fill()
        while running:
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                j, seed = running.pop(future)
                s = sets[j]
                s.in_flight -= 1
                record = future.result()  # an attempt that raises ends the collection (the log is kept)
                if s.ended:
                    _discard(record, log, s.job.task)
                    continue
                s.finished[seed] = record
                while (nxt := s.job.first_seed + len(s.attempts)) in s.finished and s.job.wants_more(
                    s.attempts
                ):
                    s.job.commit(s.attempts, s.finished.pop(nxt))
                if not s.job.wants_more(s.attempts):
                    s.ended = True
                    for extra in s.finished.values():
                        _discard(extra, log, s.job.task)
                    s.finished.clear()
                    yield j, s.job.result(s.attempts), time.perf_counter() - (s.started_s or t0)
            fill()


def _discard(record: dict, log: Callable[[str], None], task: str) -> None:
    """An attempt beyond where the serial run stops: its episode file is removed."""
    if record.get("path"):
        Path(record["path"]).unlink(missing_ok=True)
    log(f"      {task} seed {record['seed']}: beyond the serial stopping point, discarded")
