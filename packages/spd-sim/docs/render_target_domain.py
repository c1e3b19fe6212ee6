"""Render docs/target_domain.png: source vs target domain of three scenes, the three cameras each.

    MUJOCO_GL=egl uv run python packages/spd-sim/docs/render_target_domain.py

Per row one task at seed 3 after 0.3 s of settling: the source domain's top, left-wrist and right-wrist images
(spd-data's `CpuRenderer`, 224 x 168 each), then the target domain's (`SceneConfig(domain=TargetDomain())`).
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
from PIL import Image

import spd_sim
from spd_data import CpuRenderer
from spd_sim import SceneConfig, TargetDomain

TASKS = ("mugs_hang_mug", "jenga_tower_extract", "bottles_toss_in_bin")
SEED = 3
SETTLE_TICKS = 18  # 0.3 s at 60 Hz, as a trial settles


def cameras_row(task: str, config: SceneConfig) -> np.ndarray:
    """(168, 3 * 224, 3) uint8: the three cameras of `task`'s settled scene side by side."""
    scene, _ = spd_sim.reset_task(task, SEED, config)
    for _ in range(SETTLE_TICKS):
        scene.step()
    renderer = CpuRenderer(scene.model)
    try:
        rgb, _ = renderer.render_batch(scene.get_state()[None])
    finally:
        renderer.close()
    return np.concatenate(list(rgb[0]), axis=1)


def main() -> None:
    rows = []
    for task in TASKS:
        source, target = (
            cameras_row(task, SceneConfig()),
            cameras_row(task, SceneConfig(domain=TargetDomain())),
        )
        gap = np.full((source.shape[0], 6, 3), 255, np.uint8)
        rows.append(np.concatenate([source, gap, target], axis=1))
    sep = np.full((4, rows[0].shape[1], 3), 255, np.uint8)
    image = np.concatenate([part for row in rows for part in (row, sep)][:-1])
    out = Path(__file__).with_name("target_domain.png")
    Image.fromarray(image).save(out, optimize=True)
    print(f"wrote {out} {image.shape}")


if __name__ == "__main__":
    main()
