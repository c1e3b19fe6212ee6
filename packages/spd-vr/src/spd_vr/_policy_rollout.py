"""A policy in a closed loop in sim: the scored, recorded trial (`spd_vr._trial`) with a policy as its source.

    from spd_hw import JointSpeedClamp
    result = rollout(policy, "jenga_tower_extract", seed=1000, clamp=JointSpeedClamp(), record_path="r.h5")

The action source is spd-sim's `ClosedLoop` (the one policy step, shared with the real robot's policy node):
per 30 Hz policy step k, two 60 Hz ticks with the command held over both (as on the training grid):

    q = measured robot joints (56,) [rad];  images = the three cameras (K, 168, 224, 3) uint8, rendered on
    the CPU (spd-data's `CpuRenderer`) on the policy's image steps only
    command = ClosedLoop.step(q, images): policy -> queued action chunk -> `clamp.safe_command`

`policy` is anything with the `ClosedLoopPolicy` interface (spd-policy's runtime, a `spd serve` client, a
scripted test policy): spd-vr imports no policy code. `clamp` is any `CommandFilter`; spd-hw's
`JointSpeedClamp` is the one the real robot's policy node uses.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from spd_sim import ClosedLoop, ClosedLoopPolicy, CommandFilter, Scene, SceneConfig
from spd_sim.rates import TICKS_PER_POLICY_STEP, TRAIN_HZ
from spd_vr._trial import TrialResult, run_trial


def rollout(
    policy: ClosedLoopPolicy,
    task: str,
    seed: int,
    *,
    clamp: CommandFilter,
    duration_s: float = 8.0,
    record_path: str | Path | None = None,
    on_step: Callable[[int, int], None] | None = None,
    scene_config: SceneConfig = SceneConfig(),
) -> TrialResult:
    """One closed-loop trial of `task` from the randomized reset `seed` for `duration_s` [s], every command
    through `clamp`; scored by the task's rubric. `on_step(k, n)` after each of the n policy steps;
    `scene_config` builds the scene (e.g. `SceneConfig(domain=TargetDomain())`: the target domain)."""
    from spd_data import CpuRenderer

    if not duration_s > 0:
        raise ValueError(f"duration_s must be positive, got {duration_s!r}")
    n_steps = round(duration_s * TRAIN_HZ)
    loop = ClosedLoop(policy, clamp)
    renderers: list[CpuRenderer] = []

    def start(scene: Scene):
        renderer = CpuRenderer(scene.model)
        renderers.append(renderer)
        loop.reset(scene.qpos_robot)
        held = None

        def command_for(tick: int):
            nonlocal held
            if tick % TICKS_PER_POLICY_STEP == 0:
                images = None
                if loop.needs_images():
                    rgb, _ = renderer.render_batch(scene.get_state()[None])
                    images = rgb[0]
                held = loop.step(scene.qpos_robot, images)
            return held

        return command_for

    def after_tick(tick: int, _command) -> None:
        if on_step is not None and (tick + 1) % TICKS_PER_POLICY_STEP == 0:
            on_step((tick + 1) // TICKS_PER_POLICY_STEP, n_steps)

    try:
        result = run_trial(
            task,
            seed,
            start=start,
            max_ticks=n_steps * TICKS_PER_POLICY_STEP,
            operator="spd_vr._policy_rollout",
            record_path=record_path,
            on_tick=after_tick,
            scene_config=scene_config,
        )
    finally:
        for r in renderers:
            r.close()
    return dataclasses.replace(
        result, n_steps=loop.counts["policy_steps"], clamped_fraction=loop.clamped_fraction
    )
