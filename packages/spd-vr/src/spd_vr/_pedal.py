"""The three-button foot pedal: what each button does, given whether collection is paused.

    button        running                              paused
    checkpoint    checkpoint (refused while a hand      done: finish the episode (saved complete), next task
                  touches an object; a cue says so)
    pause         pause (robot holds, nothing recorded) resume
    revert        revert to the last checkpoint (the    skip: discard the episode (moved to skipped/), next
                  episode start if none was taken)      task

Every button and direct action (`skip`, `done`) also arrives from the keyboard (server terminal or the
page), from the WebSocket (`PedalPress`) and from HTTP (`POST /pedal/<action>`), so tests and tools press it
the same way an operator does. USB foot pedals are keyboards: `PedalKeys` maps their keys.
"""

from __future__ import annotations

import dataclasses

from spd_vr._errors import MessageRejected
from spd_vr._messages import CONTROL_ACTIONS, PEDAL_BUTTONS

ACTIONS: tuple[str, ...] = ("checkpoint", "pause", "resume", "revert", "skip", "done")
"""What the collection can be asked to do (the result of `resolve`)."""


def resolve(button_or_action: str, paused: bool) -> str:
    """The action a pedal button (or a direct action) means now; see the module docstring's table."""
    if button_or_action not in CONTROL_ACTIONS:
        raise MessageRejected(
            "bad_action", f"unknown pedal action {button_or_action!r}; valid: {', '.join(CONTROL_ACTIONS)}"
        )
    if button_or_action in ("skip", "done"):
        return button_or_action
    if paused:
        return {"checkpoint": "done", "pause": "resume", "revert": "skip"}[button_or_action]
    return button_or_action


@dataclasses.dataclass(frozen=True)
class PedalKeys:
    """Keys for each button, as single characters (USB foot pedals are keyboards; set theirs here)."""

    checkpoint: tuple[str, ...] = ("1", "c")
    pause: tuple[str, ...] = ("2", "p", " ")
    revert: tuple[str, ...] = ("3", "r")
    skip: tuple[str, ...] = ("s",)
    done: tuple[str, ...] = ("d",)

    def action_for(self, key: str) -> str | None:
        """The button/action name of `key`, or None for an unmapped key."""
        for name in (*PEDAL_BUTTONS, "skip", "done"):
            if key in getattr(self, name):
                return name
        return None
