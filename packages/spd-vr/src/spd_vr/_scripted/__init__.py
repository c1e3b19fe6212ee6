"""The scripted operator: demonstrations in sim without a headset, through the path a human takes.

    from spd_vr._scripted import run_scripted_episode
    result = run_scripted_episode("jenga_tower_extract", seed=3, out_dir="episodes/")   # recorded like spd-vr's

`SCRIPTS` is the literal registry task -> operator script (one module per scene).
"""

from __future__ import annotations

from spd_vr._errors import UnknownScriptedTask
from spd_vr._scripted.bottles import bottles_toss
from spd_vr._scripted.bottles_more import bottle_on_mark
from spd_vr._scripted.cups import cups_pyramid
from spd_vr._scripted.cups_more import cups_two_pyramids
from spd_vr._scripted.dishes import plate_dishes, rack_dishes
from spd_vr._scripted.jenga import jenga_push
from spd_vr._scripted.jenga_more import jenga_slide_across
from spd_vr._scripted.mugs import mug_lift
from spd_vr._scripted.mugs_more import mug_across
from spd_vr._scripted.operator import Operator, Script, hand_shape, run_scripted_episode
from spd_vr._scripted.spelling import spelling_first_letter
from spd_vr._scripted.spelling_more import spelling_sort

SCRIPTS: dict[str, Script] = {
    "bottles_stand_on_mark": bottle_on_mark,
    "bottles_toss_in_bin": bottles_toss,
    "cups_pyramid": cups_pyramid,
    "cups_stack_two_threes": cups_two_pyramids,
    "dishes_plate_dishes": plate_dishes,
    "dishes_rack_dishes": rack_dishes,
    "jenga_slide_across": jenga_slide_across,
    "jenga_tower_extract": jenga_push,
    "mugs_hang_mug": mug_lift,
    "mugs_move_across": mug_across,
    "spelling_blocks_sort_vowels_consonants": spelling_sort,
    "spelling_blocks_spelling": spelling_first_letter,
}
"""Task name -> operator script."""


def script_for(task: str) -> Script:
    """The operator script of `task`; `UnknownScriptedTask` (a LookupError) names the scripted tasks."""
    try:
        return SCRIPTS[task]
    except KeyError:
        raise UnknownScriptedTask(task, scripted_tasks()) from None


def scripted_tasks() -> list[str]:
    """The tasks the scripted operator can perform, sorted."""
    return sorted(SCRIPTS)


__all__ = [
    "SCRIPTS",
    "Operator",
    "Script",
    "hand_shape",
    "run_scripted_episode",
    "script_for",
    "scripted_tasks",
]
