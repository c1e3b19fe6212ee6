"""Rebuilding a sim episode's scene from its logged task sample (spd-sim's `tasks.reconstruct`)."""

from __future__ import annotations

from typing import Any


def scene_model_for(task_sample: dict[str, Any]):
    """The compiled scene model of a logged task sample: the `build_model` argument of spd-data's
    `render_dataset` (states come from the episode rows, so the model is all it needs)."""
    from spd_sim import tasks

    scene = tasks.reconstruct(task_sample)
    return scene.model
