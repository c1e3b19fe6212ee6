"""Resumable stages: each finished stage leaves a marker file carrying the hash of its configuration.

    stages = StageRunner(Path("runs/study"), total=12)
    result = stages.run("pretrain-w32c8", {"steps": 400, ...}, lambda: train(...), outputs=[run_dir])

    results = stages.run_all([Stage("collect-a", {...}, partial(collect, "a")), ...], workers=8)

`run` skips a stage whose marker `OUT/stages/<name>.json` holds the same configuration hash and returns the
result recorded there. Without a marker the stage runs; its function resumes what an interrupted run left
(episodes, dataset files, rendered frames, training checkpoints). With a marker of another configuration
the stage's `outputs` are deleted first and it runs afresh (a changed upstream stage changes the hash of
every stage that names it in its configuration). `run_all` does the same for independent stages, running
those not finished in up to `workers` processes side by side (`spd_apps.process_pool`): the parent writes
each marker as its stage finishes, so an interrupted parallel run resumes like a serial one. A marker records: the configuration and its hash, the
result (JSON), the wall time of the run that finished it [s], whether it resumed earlier work, and when.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

STAGES_DIR = "stages"
"""Marker folder inside the run folder."""


def config_hash(config: dict[str, Any]) -> str:
    """16 hex digits of the SHA-256 of the configuration as sorted JSON (stable across runs)."""
    text = json.dumps(config, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def read_markers(out: str | Path) -> dict[str, dict[str, Any]]:
    """Every marker of a run folder: stage name -> marker (empty when none finished yet)."""
    folder = Path(out) / STAGES_DIR
    if not folder.is_dir():
        return {}
    markers = {}
    for path in sorted(folder.glob("*.json")):
        marker = json.loads(path.read_text())
        markers[marker["stage"]] = marker
    return markers


@dataclasses.dataclass(frozen=True)
class Stage:
    """One stage for `StageRunner.run_all`: `fn` returns the JSON result its marker keeps; it must pickle
    (a module-level function or a `functools.partial` of one) when the stages run in processes."""

    name: str
    config: dict[str, Any]
    fn: Callable[[], dict[str, Any]]
    title: str = ""
    outputs: tuple[Path, ...] = ()


class StageRunner:
    """Runs named stages in order with numbered progress lines, skipping those finished with the same config."""

    def __init__(self, out: str | Path, total: int, log: Callable[[str], None] | None = None):
        self.out = Path(out)
        self.total = total
        self.k = 0
        self.log = log or (lambda line: print(line, flush=True))
        self.ran: list[str] = []
        """Stages this call ran (not skipped)."""
        self.skipped: list[str] = []

    def marker_path(self, name: str) -> Path:
        return self.out / STAGES_DIR / f"{name}.json"

    def run(
        self,
        name: str,
        config: dict[str, Any],
        fn: Callable[[], dict[str, Any]],
        *,
        title: str = "",
        outputs: list[Path] = (),
    ) -> dict[str, Any]:
        """Run stage `name` (or skip it, see the module docstring); returns its result dict."""
        return self.run_all([Stage(name, config, fn, title, tuple(outputs))])[0]

    def run_all(
        self, stages: list[Stage], workers: int = 1, run: Callable[..., Any] | None = None
    ) -> list[dict[str, Any]]:
        """Run independent `stages` (none reads another's output), up to `workers` at a time in processes
        (1: one after the other in this process); returns their results in the order given. Finished stages
        are skipped as in `run`. A stage that fails lets the others running finish and write their markers,
        then its error is raised. `run` schedules the stage bodies (default
        `spd_apps.process_pool.run_in_processes`; `spd_apps.study_collection.collect_in_processes` spreads
        the attempts of collection stages): (fns, workers, labels=, log=, on_start=) -> iterator of
        (index, result, wall s) as each finishes."""
        from spd_apps.process_pool import run_in_processes

        run = run or run_in_processes
        results: dict[int, dict[str, Any]] = {}
        todo: list[tuple[int, Stage, str]] = []  # (index, stage, progress line)
        for i, stage in enumerate(stages):
            self.k += 1
            head = f"[{self.k}/{self.total}] {stage.name}" + (f": {stage.title}" if stage.title else "")
            done = self._finished_result(stage, head)
            if done is None:
                todo.append((i, stage, head))
            else:
                results[i] = done
        resumed = [any(p.exists() for p in stage.outputs) for _, stage, _ in todo]

        def started(j: int) -> None:
            self.log(todo[j][2] + (" (resuming earlier work)" if resumed[j] else "") + " ...")

        fns = [stage.fn for _, stage, _ in todo]
        names = [stage.name for _, stage, _ in todo]
        for j, result, wall_s in run(fns, workers, labels=names, log=self.log, on_start=started):
            i, stage, _ = todo[j]
            self._write_marker(stage, result, wall_s, resumed[j])
            self.log(
                f"      {stage.name} done in {wall_s:.1f} s"
                if workers > 1
                else f"      done in {wall_s:.1f} s"
            )
            self.ran.append(stage.name)
            results[i] = result
        return [results[i] for i in range(len(stages))]

    def _finished_result(self, stage: Stage, head: str) -> dict[str, Any] | None:
        """The recorded result of a stage finished with the same configuration, else None (a marker of
        another configuration is removed with the stage's outputs)."""
        path = self.marker_path(stage.name)
        if not path.exists():
            return None
        marker = json.loads(path.read_text())
        if marker.get("config_hash") == config_hash(stage.config):
            self.log(f"{head} -- done earlier ({marker['wall_s']:.0f} s), skipped")
            self.skipped.append(stage.name)
            return marker["result"]
        self.log(f"{head} -- its configuration changed since it finished: redoing it")
        for p in stage.outputs:
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
        path.unlink()
        return None

    def _write_marker(self, stage: Stage, result: dict, wall_s: float, resumed: bool) -> None:
        marker = {
            "stage": stage.name,
            "config_hash": config_hash(stage.config),
            "config": stage.config,
            "result": result,
            "wall_s": wall_s,
            "resumed": resumed,
            "finished_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }
        path = self.marker_path(stage.name)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(marker, indent=1, default=str))
        os.replace(tmp, path)  # a marker exists whole or not at all
