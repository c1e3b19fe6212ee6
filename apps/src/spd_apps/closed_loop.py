"""A policy in a closed loop in sim: spd-sim scene, rendered cameras, 30 Hz control, joint-speed clamp.

Per 30 Hz policy step k (two 60 Hz sim ticks, the command held over both, as on the training grid):

    q = measured robot joints (56,) [rad];  images = the three cameras (224x168) on image steps (every 8th)
    actions = policy.step(q, prev_action, t = k / 30 s, images)   -> the next 8 actions on image steps
    a = next queued action (held when the queue runs dry), clamped to the joint-speed limit, then
    scene.step(a) twice; the rubric scores every tick; optionally every tick is recorded with
    spd-data's SimEpisodeWriter, so `spd view episode` shows a rollout like a demonstration.

`policy` is anything with `reset()`, `is_image_step()`, `step(q_rad, prev_action_rad, t_s, images)`:
`PolicyRuntime` (local, spd-policy's rolling-KV-cache engine) or `RemotePolicy` (`spd serve`).
The speed clamp belongs in spd-hw's safety layer (its follower has one for the real arms).
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from spd_sim import joints
from spd_sim.rates import CONTROL_DT_S, CONTROL_HZ, TRAIN_HZ

TICKS_PER_POLICY_STEP = CONTROL_HZ // TRAIN_HZ  # 2
SETTLE_S = 0.3
"""Objects settle this long before the first step (as in scripted collection, so starts match the data)."""


@dataclasses.dataclass(frozen=True)
class JointSpeedClamp:
    """|a[t] - a[t-1]| <= limit * dt per joint; arm and hand limits in [rad/s]."""

    arm_rad_s: float = 2.0
    hand_rad_s: float = 6.0

    def limits_rad_s(self) -> np.ndarray:
        v = np.full(joints.NUM_JOINTS, self.hand_rad_s)
        for side in joints.SIDES:
            v[joints.arm_slice(side)] = self.arm_rad_s
        return v

    def apply(self, a_rad: np.ndarray, prev_rad: np.ndarray, dt_s: float) -> np.ndarray:
        step = self.limits_rad_s() * dt_s
        return prev_rad + np.clip(np.asarray(a_rad) - prev_rad, -step, step)


@dataclasses.dataclass
class RolloutResult:
    task: str
    seed: int
    score: int
    max_score: int
    stages_reached: int
    """Highest rubric score reached at any tick."""
    success: bool
    n_steps: int
    clamped_fraction: float
    """Fraction of joint commands (steps x 56 joints) that the speed clamp changed."""
    wall_s: float
    path: str | None


def rollout(
    policy,
    task: str,
    seed: int,
    *,
    duration_s: float = 8.0,
    clamp: JointSpeedClamp = JointSpeedClamp(),
    record_path: str | Path | None = None,
    on_step: Callable[[int, int], None] | None = None,
) -> RolloutResult:
    """One closed-loop trial of `task` from the randomized reset `seed`; scored by the task's rubric."""
    from spd_data.render import CpuRenderer
    from spd_sim import tasks
    from spd_sim.contacts import hand_object_contacts
    from spd_sim.scoring import task_scorer

    t0 = time.perf_counter()
    scene, sample = tasks.reset_task(task, seed=seed)
    for _ in range(round(SETTLE_S * CONTROL_HZ)):
        scene.step()
    scorer = task_scorer(task, scene)
    renderer = CpuRenderer(scene.model)
    writer = None
    if record_path is not None:
        from spd_data import SimEpisodeWriter

        record_path = Path(record_path)
        if record_path.exists():
            record_path.unlink()
        writer = SimEpisodeWriter(
            record_path,
            scene.model,
            json.loads(sample.to_json()),
            versions={"operator": "spd deploy (policy)"},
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
            a = joints.clip_to_limits(np.asarray(a, np.float64))
            safe = clamp.apply(a, prev, 1.0 / TRAIN_HZ)
            clamped += int(np.count_nonzero(np.abs(safe - a) > 1e-9))
            for _ in range(TICKS_PER_POLICY_STEP):
                if writer is not None:
                    touching = hand_object_contacts(scene)
                    writer.append(
                        t_ns0 + round(tick * CONTROL_DT_S * 1e9),
                        safe,
                        scene.data,
                        (bool(touching["left"]), bool(touching["right"])),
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
    )
