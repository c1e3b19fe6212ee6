"""The scene registry: a literal dict from scene name to its builder module's `build` function."""

from __future__ import annotations

from spd_sim._errors import UnknownNameError
from spd_sim._scene import SceneBuilder
from spd_sim._scenes import bottles, cups, dishes, jenga, mugs, spelling_blocks

SCENES: dict[str, SceneBuilder] = {
    "bottles": bottles.build,
    "cups": cups.build,
    "dishes": dishes.build,
    "jenga": jenga.build,
    "mugs": mugs.build,
    "spelling_blocks": spelling_blocks.build,
}


def scene_builder(name: str) -> SceneBuilder:
    try:
        return SCENES[name]
    except KeyError:
        raise UnknownNameError("scene", name, SCENES) from None


def scene_names() -> list[str]:
    return sorted(SCENES)
