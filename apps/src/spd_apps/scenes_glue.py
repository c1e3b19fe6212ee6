"""Rebuilding a sim episode's scene from its logged task sample (spd-sim's `tasks.reconstruct`)."""

from __future__ import annotations

from typing import Any


def scene_model_for(task_sample: dict[str, Any]):
    """(model, initial state) of the scene a task sample describes; the `build_model` of spd-data's render."""
    from spd_sim import tasks

    scene = tasks.reconstruct(task_sample)
    return scene.model
