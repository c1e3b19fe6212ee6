"""A policy in a closed loop in sim: spd-sim scene, rendered cameras, 30 Hz control, a command safety filter.

    from spd_hw import JointSpeedClamp
    result = rollout(policy, "jenga_tower_extract", seed=1000, clamp=JointSpeedClamp(), record_path="r.h5")

Per 30 Hz policy step k (two 60 Hz sim ticks, the command held over both, as on the training grid):

    q = measured robot joints (56,) [rad];  images = the three cameras (224x168) on image steps (every 8th)
    actions = policy.step(q, prev_action, t = k / 30 s, images)   -> the next 8 actions on image steps
    a = next queued action (held when the queue runs dry), through `clamp.safe_command` (joint limits, joint
    speed), then scene.step(a) twice; the rubric scores every tick; optionally every tick is recorded with
    spd-data's SimEpisodeWriter, so `spd view episode` shows a rollout like a demonstration.

`policy` is anything with the `RolloutPolicy` interface (spd-policy's runtime, a `spd serve` client, a
scripted test policy): spd-vr imports no policy code. `clamp` is anything with `CommandFilter`'s
`safe_command`; spd-hw's `JointSpeedClamp` is the one the real robot's policy node uses.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np

from spd_sim import joints
from spd_sim.rates import CONTROL_DT_S, CONTROL_HZ, TICKS_PER_POLICY_STEP, TRAIN_HZ

SETTLE_S = 0.3
"""Objects settle this long [s] before the first step (as in scripted collection, so starts match the data)."""


class RolloutPolicy(Protocol):
    """The 30 Hz policy step interface the rollout drives."""

    def reset(self) -> None:
        """Start a new episode (clears the policy's history)."""

    def is_image_step(self) -> bool:
        """Whether the next `step` needs the camera images."""

    def step(
        self, q_rad: np.ndarray, prev_action_rad: np.ndarray, t_s: float, images: np.ndarray | None
    ) -> np.ndarray | None:
        """Measured joints (56,) [rad], previous command (56,) [rad], time [s], images (K, 168, 224, 3) uint8
        on image steps (else None) -> (n, 56) next actions [rad], or None to keep the queued ones."""


class CommandFilter(Protocol):
    """The safety filter between policy and robot (spd-hw's `JointSpeedClamp`)."""

    def safe_command(self, a_rad: np.ndarray, prev_rad: np.ndarray, dt_s: float) -> tuple[np.ndarray, int]:
        """(command (56,) [rad], joints changed by the speed limit)."""


@dataclasses.dataclass
class RolloutResult:
    task: str
    seed: int
    score: int
    max_score: int
    stages_reached: int
    """Highest rubric score reached at any tick."""
    success: bool
    """The task's success stage was reached at some tick."""
    n_steps: int
    """30 Hz policy steps."""
    clamped_fraction: float
    """Fraction of joint commands (steps x 56 joints) that the speed limit changed."""
    wall_s: float
    path: str | None
    """The recorded episode, or None."""
    stage_names: tuple[str, ...] = ()
    """The rubric's stage names 1..max_score."""


def rollout(
    policy: RolloutPolicy,
    task: str,
    seed: int,
    *,
    clamp: CommandFilter,
    duration_s: float = 8.0,
    record_path: str | Path | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> RolloutResult:
    """One closed-loop trial of `task` from the randomized reset `seed` for `duration_s` [s], every command
    through `clamp`; scored by the task's rubric. `on_step(k, n)` after each of the n policy steps."""
    from spd_data import CpuRenderer, SimEpisodeWriter
    from spd_sim import task_scorer, tasks
    from spd_vr._collection import hand_contacts

    if not duration_s > 0:
        raise ValueError(f"duration_s must be positive, got {duration_s!r}")
    t0 = time.perf_counter()
    scene, sample = tasks.reset_task(task, seed=seed)
    for _ in range(round(SETTLE_S * CONTROL_HZ)):
        scene.step()
    scorer = task_scorer(task, scene)
    renderer = CpuRenderer(scene.model)
    writer = None
    if record_path is not None:
        record_path = Path(record_path)
        if record_path.exists():
            record_path.unlink()
        writer = SimEpisodeWriter(
            record_path,
            scene.model,
            json.loads(sample.to_json()),
            versions={"operator": "spd_vr._policy_rollout"},
        )
    policy.reset()
    n_steps = round(duration_s * TRAIN_HZ)
    prev = scene.qpos_robot
    queue: list[np.ndarray] = []
    clamped, tick = 0, 0
    t_ns0 = time.monotonic_ns()
    try:
        for k in range(n_steps):
            q = scene.qpos_robot
            images = None
            if policy.is_image_step():
                rgb, _ = renderer.render_batch(scene.get_state()[None])
                images = rgb[0]
            actions = policy.step(q, prev, k / TRAIN_HZ, images)
            if actions is not None:
                queue = [a for a in np.asarray(actions)]
            a = queue.pop(0) if queue else prev
            safe, n_clamped = clamp.safe_command(a, prev, 1.0 / TRAIN_HZ)
            clamped += n_clamped
            for _ in range(TICKS_PER_POLICY_STEP):
                if writer is not None:
                    writer.append(
                        t_ns0 + round(tick * CONTROL_DT_S * 1e9), safe, scene.data, hand_contacts(scene)
                    )
                scene.step(safe)
                tick += 1
                scorer.update(scene)
            prev = safe
            if on_step is not None:
                on_step(k + 1, n_steps)
        if writer is not None:
            writer.close(complete=True)
    finally:
        renderer.close()
        if writer is not None:
            writer.close(complete=False)
    return RolloutResult(
        task=task,
        seed=seed,
        score=scorer.score,
        max_score=scorer.max_score,
        stages_reached=scorer.best,
        success=scorer.reached_success,
        n_steps=n_steps,
        clamped_fraction=clamped / max(n_steps * joints.NUM_JOINTS, 1),
        wall_s=time.perf_counter() - t0,
        path=None if record_path is None else str(record_path),
        stage_names=tuple(scorer.stages),
    )
