"""Pedal semantics: what each of the three buttons means while running and while paused."""

import pytest

from spd_vr._errors import MessageRejected
from spd_vr._pedal import PedalKeys, resolve


def test_buttons_while_running():
    assert [resolve(b, paused=False) for b in ("checkpoint", "pause", "revert")] == [
        "checkpoint",
        "pause",
        "revert",
    ]


def test_buttons_while_paused_finish_resume_or_skip():
    assert [resolve(b, paused=True) for b in ("checkpoint", "pause", "revert")] == ["done", "resume", "skip"]


def test_direct_actions_mean_the_same_in_both_states():
    for paused in (False, True):
        assert resolve("skip", paused) == "skip" and resolve("done", paused) == "done"


def test_unknown_button_is_rejected_naming_the_valid_ones():
    with pytest.raises(MessageRejected, match="checkpoint, pause, revert"):
        resolve("jump", paused=False)


def test_keys_map_to_buttons():
    keys = PedalKeys()
    assert keys.action_for("1") == "checkpoint" and keys.action_for(" ") == "pause"
    assert keys.action_for("3") == "revert" and keys.action_for("x") is None
