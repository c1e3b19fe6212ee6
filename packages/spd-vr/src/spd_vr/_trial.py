"""One scored, recorded trial of a task in sim: the skeleton the policy rollout and the scripted operator share.

    result = run_trial("jenga_tower_extract", 3, start=my_source, max_ticks=480, record_path="t.h5",
                       operator="my_source")

    scene, sample = reset_task(task, seed)            spd-sim's task registry: everything randomized from `seed`
    SETTLE_S of physics without a command             objects settle (a human takes the headset on meanwhile)
    scorer = task_scorer(task, scene)                 the task's rubric + success stage
    writer = SimEpisodeWriter(record_path, ...)       optional; the task sample is logged in the file
    command_for = start(scene)                        the action source, built on the settled scene
    per 60 Hz control tick t < max_ticks:
        command = command_for(t)                      (56,) [rad], or None: the source is done, the trial ends
        writer.append(t_ns, command, state, contacts) the state before the command (as spd-vr collection)
        scene.step(command); scorer.update(scene); on_tick(t, command)

The action source is the only difference between a trial kind: `spd_vr.rollout` starts a policy's
`spd_sim.ClosedLoop` (rendered cameras, 30 Hz steps held over two ticks), `spd_vr.run_scripted_episode` the scripted
operator through spd-retarget's `Retargeter`. Both return a `TrialResult`; `summarize_trials` tabulates them.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from spd_sim import Scene, SceneConfig
from spd_sim.rates import CONTROL_DT_S, CONTROL_HZ

SETTLE_S = 0.3
"""Objects settle this long [s] before the first tick (the same for every trial kind, so starts match)."""

CommandSource = Callable[[int], "np.ndarray | None"]
"""tick t (60 Hz, from 0) -> the command (56,) [rad] for that tick, or None when the source is done."""


@dataclasses.dataclass
class TrialResult:
    """One trial: rubric scores, whether the success stage was met, its length, the recorded file."""

    task: str
    seed: int
    score: int
    """Rubric score at the end."""
    max_score: int
    stages_reached: int
    """Highest rubric score reached at any tick (the latched view of the score)."""
    success: bool
    """The score at the end meets the task's success stage (a scripted attempt is kept then)."""
    reached_success: bool
    """The task's success stage was reached at some tick (what a policy evaluation counts)."""
    n_ticks: int
    """60 Hz control ticks run."""
    wall_s: float
    path: str | None
    """The recorded episode (spd-data sim episode), or None."""
    stage_names: tuple[str, ...] = ()
    """The rubric's stage names 1..max_score."""
    n_steps: int = 0
    """30 Hz policy steps (a policy rollout; 0 for the scripted operator)."""
    clamped_fraction: float = 0.0
    """Fraction of joint commands (steps x 56 joints) the joint-speed clamp changed (a policy rollout)."""


def run_trial(
    task: str,
    seed: int,
    *,
    start: Callable[[Scene], CommandSource],
    max_ticks: int | Callable[[Scene], int],
    operator: str,
    record_path: str | Path | None = None,
    on_tick: Callable[[int, np.ndarray], None] | None = None,
    scene_config: SceneConfig = SceneConfig(),
) -> TrialResult:
    """Run one trial (see the module docstring); `n_steps` and `clamped_fraction` are left to the caller.

    `start(scene)` builds the action source on the settled scene; `max_ticks` is a tick count or a function
    of the scene (e.g. the task's target duration); `operator` is logged in the episode's versions;
    `on_tick(t, command)` runs after tick t's physics and scoring. An existing `record_path` is replaced
    (a trial is regenerated exactly from its seed). `scene_config` builds the scene (e.g. `domain`: the
    target domain; `spd_sim.reconstruct` of the logged sample rebuilds it)."""
    from spd_data import SimEpisodeWriter
    from spd_sim import actuation_name, task_scorer, tasks
    from spd_vr._collection_session import hand_contacts

    t0 = time.perf_counter()
    scene, sample = tasks.reset_task(task, seed=seed, config=scene_config)
    for _ in range(round(SETTLE_S * CONTROL_HZ)):
        scene.step()
    scorer = task_scorer(task, scene)
    writer = None
    if record_path is not None:
        record_path = Path(record_path)
        if record_path.exists():
            record_path.unlink()
        # The recorded initial state is the settled scene, so the task sample alone does not reproduce it;
        # the episode's first state row does (replay starts from recorded states).
        writer = SimEpisodeWriter(
            record_path,
            scene.model,
            json.loads(sample.to_json()),
            versions={"operator": operator},
            actuation=actuation_name(scene_config.actuation),
        )
    command_for = start(scene)
    limit = max_ticks(scene) if callable(max_ticks) else int(max_ticks)
    n_ticks = 0
    t_ns0 = time.monotonic_ns()
    try:
        for tick in range(limit):
            command = command_for(tick)
            if command is None:
                break
            if writer is not None:
                writer.append(
                    t_ns0 + round(tick * CONTROL_DT_S * 1e9), command, scene.data, hand_contacts(scene)
                )
            scene.step(command)
            n_ticks += 1
            scorer.update(scene)
            if on_tick is not None:
                on_tick(tick, command)
        if writer is not None:
            writer.close(complete=True)
    finally:
        if writer is not None:
            writer.close(complete=False)
    return TrialResult(
        task=task,
        seed=seed,
        score=scorer.score,
        max_score=scorer.max_score,
        stages_reached=scorer.best,
        success=scorer.success,
        reached_success=scorer.reached_success,
        n_ticks=n_ticks,
        wall_s=time.perf_counter() - t0,
        path=None if record_path is None else str(record_path),
        stage_names=tuple(scorer.stages),
    )


def summarize_trials(results: list[TrialResult]) -> dict[str, dict[str, Any]]:
    """Per task: `episodes`, `success_rate` (score at the end meets the success stage), `mean_score` (at the
    end) and `max_score`; tasks sorted by name (`spd script`'s table and JSON)."""
    by_task: dict[str, list[TrialResult]] = {}
    for r in results:
        by_task.setdefault(r.task, []).append(r)
    return {
        task: {
            "episodes": len(rs),
            "success_rate": sum(r.success for r in rs) / len(rs),
            "mean_score": float(np.mean([r.score for r in rs])),
            "max_score": rs[0].max_score,
        }
        for task, rs in sorted(by_task.items())
    }
