"""The task registry: prompts, target durations, randomized resets, and exact reconstruction.

    scene, sample = reset_task("jenga_tower", seed=3)   # draws and logs every random value
    again = reconstruct(sample)                          # bitwise-identical model parameters and qpos

A task names its scene, the scene layout options, a prompt (a string, or a function of the sample values),
a target duration, and optionally a progress rubric (`spd_sim._progress_rubrics`). Every random value is drawn through
a `Sampler`, so `TaskSample.values` holds all of them; `reconstruct` replays them, never the RNG.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import mujoco

from spd_sim._errors import InvalidInputError, InvalidTaskSample, UnknownNameError
from spd_sim._sampling import Sampler, TaskSample
from spd_sim._scene import Scene, SceneConfig, compile_scene
from spd_sim._scenes.registry import scene_builder, scene_names


@dataclasses.dataclass(frozen=True)
class Task:
    """One task of the collected dataset."""

    name: str
    scene: str
    prompt: str | Callable[[dict[str, Any]], str]
    """Natural-language instruction; a function gets the sample values (e.g. a random target word)."""
    target_duration_s: float
    options: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Scene layout options passed to the scene builder."""
    draw: Callable[[Sampler], None] | None = None
    """Task-level random values drawn before the scene (e.g. the word to spell); stored in the sample."""
    rubric: str | None = None
    """Name of the progress rubric in `spd_sim._progress_rubrics.RUBRICS` (evaluation tasks only)."""
    success_score: int | None = None
    """Rubric score that counts as a success in evaluation and scripted collection; None: the maximum."""

    def prompt_for(self, values: dict[str, Any]) -> str:
        return self.prompt(values) if callable(self.prompt) else self.prompt


_TASKS: dict[str, Task] = {}


def register(task: Task) -> Task:
    """Add a task; its scene must exist and its name must be new."""
    if task.name in _TASKS:
        raise InvalidInputError(f"task {task.name!r} is already registered; give the new task another name")
    if task.scene not in scene_names():
        raise UnknownNameError("scene", task.scene, scene_names())
    _TASKS[task.name] = task
    return task


def get(name: str) -> Task:
    _ensure_builtin()
    try:
        return _TASKS[name]
    except KeyError:
        raise UnknownNameError("task", name, _TASKS) from None


def list_tasks(scene: str | None = None) -> list[str]:
    """Task names, sorted; only those of `scene` if given."""
    _ensure_builtin()
    if scene is not None and scene not in scene_names():
        raise UnknownNameError("scene", scene, scene_names())
    return sorted(n for n, t in _TASKS.items() if scene in (None, t.scene))


def _ensure_builtin() -> None:
    if not _TASKS:
        from spd_sim import _task_library  # noqa: F401  (registers the built-in tasks on import)


def _software() -> dict[str, str]:
    from spd_sim import __version__

    return {"spd_sim": __version__, "mujoco": mujoco.__version__}


def _build(task: Task, sampler: Sampler, config: SceneConfig) -> Scene:
    if task.draw is not None:
        task.draw(sampler)
    return compile_scene(task.scene, scene_builder(task.scene), sampler, task.options, config)


def reset_task(name: str, seed: int, config: SceneConfig = SceneConfig()) -> tuple[Scene, TaskSample]:
    """Build `name`'s scene with everything randomized from `seed`; returns the scene and its sample."""
    task = get(name)
    sampler = Sampler(seed=seed)
    scene = _build(task, sampler, config)
    sample = TaskSample(
        task=name, scene=task.scene, seed=int(seed), values=sampler.values, software=_software()
    )
    scene.task = task
    scene.sample = sample
    scene.prompt = task.prompt_for(sample.values)
    return scene, sample


def reconstruct(sample: TaskSample | dict | str, config: SceneConfig = SceneConfig()) -> Scene:
    """Rebuild the scene of a logged sample exactly (same compiled parameters, bitwise-equal initial qpos)."""
    if isinstance(sample, str):
        sample = TaskSample.from_json(sample)
    elif isinstance(sample, dict):
        sample = TaskSample.from_dict(sample)
    task = get(sample.task)
    if task.scene != sample.scene:
        raise InvalidTaskSample(
            f"task sample says scene {sample.scene!r} but task {sample.task!r} uses scene {task.scene!r}"
        )
    sampler = Sampler(values=sample.values)
    scene = _build(task, sampler, config)
    extra = sampler.unused_keys()
    if extra:
        raise InvalidTaskSample(f"task sample has values this task never draws: {extra[:5]}")
    scene.task = task
    scene.sample = sample
    scene.prompt = task.prompt_for(sample.values)
    return scene


def build_scene(
    name: str, seed: int = 0, options: dict | None = None, config: SceneConfig = SceneConfig()
) -> Scene:
    """A scene without a task (e.g. for viewing): randomized from `seed` with the given layout options."""
    sampler = Sampler(seed=seed)
    return compile_scene(name, scene_builder(name), sampler, options, config)


__all__ = [
    "Task",
    "build_scene",
    "get",
    "list_tasks",
    "reconstruct",
    "register",
    "reset_task",
]
