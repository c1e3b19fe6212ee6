"""The sim loop's input arbitration: one source drives the robot at a time (headset first, the debug view's
gizmos only when no headset drives or after an explicit hand-over)."""

from __future__ import annotations

import time

import pytest

from spd_vr import Collection, CollectionConfig, SimLoop
from spd_vr._errors import InvalidConfigError
from spd_vr._messages import HandsMessage
from spd_vr._sim_loop import INPUT_SOURCES, SimLoopConfig

GIZMO_SEQ = 1 << 30


def _frame(seq: int) -> HandsMessage:
    return HandsMessage(seq, 0.0, None, {"left": None, "right": None})


def _loop(retargeter, **config) -> SimLoop:
    return SimLoop(
        Collection(CollectionConfig(scene="jenga", out_dir=None, seed=1)), retargeter, SimLoopConfig(**config)
    )


def test_gizmos_drive_only_while_no_headset_does(retargeter):
    sim = _loop(retargeter, hand_timeout_s=30.0, source_release_s=30.0)
    sim.submit_hands(_frame(GIZMO_SEQ + 1), "gizmos")
    sim.tick()
    assert (sim.active_source, sim.hand_seq_applied) == ("gizmos", GIZMO_SEQ + 1)
    sim.submit_hands(_frame(7), "headset")
    for k in range(5):  # both keep sending: only the headset's frames are applied
        sim.submit_hands(_frame(GIZMO_SEQ + 2 + k), "gizmos")
        sim.tick()
        assert (sim.active_source, sim.hand_seq_applied) == ("headset", 7)
    assert sim.frames_dropped["gizmos"] == 5 and sim.frames_dropped["headset"] == 0


def test_a_headset_frame_gap_holds_the_robot_instead_of_handing_it_to_the_gizmos(retargeter):
    sim = _loop(retargeter, hand_timeout_s=0.02, source_release_s=30.0)
    sim.submit_hands(_frame(3), "headset")
    sim.tick()
    held = sim.last_command.copy()
    time.sleep(0.05)  # past hand_timeout_s, well within source_release_s
    sim.submit_hands(_frame(GIZMO_SEQ + 1), "gizmos")
    sim.tick()
    assert sim.active_source == "headset" and sim.hand_seq_applied == 3
    assert (sim.last_command == held).all()  # the robot holds


def test_a_headset_silent_past_the_release_time_leaves_control_to_the_gizmos(retargeter):
    sim = _loop(retargeter, hand_timeout_s=0.01, source_release_s=0.02)
    sim.submit_hands(_frame(3), "headset")
    sim.tick()
    time.sleep(0.05)  # past source_release_s
    sim.submit_hands(_frame(GIZMO_SEQ + 1), "gizmos")
    sim.tick()
    assert (sim.active_source, sim.hand_seq_applied) == ("gizmos", GIZMO_SEQ + 1)


def test_hand_over_gives_the_gizmos_control_over_a_driving_headset_and_back(retargeter):
    sim = _loop(retargeter, hand_timeout_s=30.0, source_release_s=30.0)
    sim.submit_hands(_frame(3), "headset")
    sim.submit_hands(_frame(GIZMO_SEQ + 1), "gizmos")
    sim.hand_over("gizmos")
    sim.tick()
    assert (sim.active_source, sim.hand_seq_applied) == ("gizmos", GIZMO_SEQ + 1)
    sim.hand_over("headset")
    sim.tick()
    assert (sim.active_source, sim.hand_seq_applied) == ("headset", 3)


def test_unknown_input_source_is_refused_with_the_valid_ones(retargeter):
    sim = _loop(retargeter)
    for call in (lambda: sim.hand_over("keyboard"), lambda: sim.submit_hands(_frame(1), "keyboard")):
        with pytest.raises(InvalidConfigError) as e:
            call()
        assert all(s in str(e.value) for s in INPUT_SOURCES)
