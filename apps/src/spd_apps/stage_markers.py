"""Resumable stages: each finished stage leaves a marker file carrying the hash of its configuration.

    stages = StageRunner(Path("runs/study"), total=12)
    result = stages.run("pretrain-w32c8", {"steps": 400, ...}, lambda: train(...), outputs=[run_dir])

`run` skips a stage whose marker `OUT/stages/<name>.json` holds the same configuration hash and returns the
result recorded there. Without a marker the stage runs; its function resumes what an interrupted run left
(episodes, dataset files, rendered frames, training checkpoints). With a marker of another configuration
the stage's `outputs` are deleted first and it runs afresh (a changed upstream stage changes the hash of
every stage that names it in its configuration). A marker records: the configuration and its hash, the
result (JSON), the wall time of the run that finished it [s], whether it resumed earlier work, and when.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import os
import shutil
import time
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
        self.k += 1
        head = f"[{self.k}/{self.total}] {name}" + (f": {title}" if title else "")
        digest = config_hash(config)
        path = self.marker_path(name)
        if path.exists():
            marker = json.loads(path.read_text())
            if marker.get("config_hash") == digest:
                self.log(f"{head} -- done earlier ({marker['wall_s']:.0f} s), skipped")
                self.skipped.append(name)
                return marker["result"]
            self.log(f"{head} -- its configuration changed since it finished: redoing it")
            for p in outputs:
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
            path.unlink()
        resumed = any(p.exists() for p in outputs)
        self.log(head + (" (resuming earlier work)" if resumed else "") + " ...")
        t0 = time.perf_counter()
        result = fn()
        wall_s = time.perf_counter() - t0
        marker = {
            "stage": name,
            "config_hash": digest,
            "config": config,
            "result": result,
            "wall_s": wall_s,
            "resumed": resumed,
            "finished_utc": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(marker, indent=1, default=str))
        os.replace(tmp, path)  # a marker exists whole or not at all
        self.log(f"      done in {wall_s:.1f} s")
        self.ran.append(name)
        return result
