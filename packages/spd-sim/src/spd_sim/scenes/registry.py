"""The scene registry: a literal dict from scene name to its builder module's `build` function."""

from __future__ import annotations

from spd_sim.errors import UnknownNameError
from spd_sim.scene import SceneBuilder
from spd_sim.scenes import jenga

SCENES: dict[str, SceneBuilder] = {
    "jenga": jenga.build,
}


def scene_builder(name: str) -> SceneBuilder:
    try:
        return SCENES[name]
    except KeyError:
        raise UnknownNameError("scene", name, SCENES) from None


def scene_names() -> list[str]:
    return sorted(SCENES)
