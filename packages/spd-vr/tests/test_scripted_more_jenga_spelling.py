"""The second scripted tasks of the jenga and spelling scenes: a brick slid across with a hand-over between the
hands (`jenga_slide_across`), the blocks sorted by colour class (`spelling_blocks_sort_vowels_consonants`).

Each runs one seed through the scored trial, cut short once its first stage is due (the whole episodes and
their success rates are in apps/README.md's scripted-operator table), plus the scripts' pure helpers."""

from __future__ import annotations

import numpy as np
import pytest

from spd_vr._scripted.jenga_more import RelayConfig, trailing_rotation
from spd_vr._scripted.spelling import PushConfig, pusher_rotation

JENGA_SEED = 0
"""The left brick next to the midline is given by the left hand within ~5 s."""
SPELLING_SEED = 10
"""Two vowels lie just short of the margin on the left (y 0.04 m): pushed further left first, within ~15 s."""


@pytest.mark.parametrize(
    ("task", "seed", "duration_s"),
    [
        ("jenga_slide_across", JENGA_SEED, 7.0),
        ("spelling_blocks_sort_vowels_consonants", SPELLING_SEED, 15.0),
    ],
)
def test_the_script_reaches_the_first_stage(task, seed, duration_s):
    from spd_vr._scripted import run_scripted_episode, scripted_tasks

    assert task in scripted_tasks()
    result = run_scripted_episode(task, seed, None, max_duration_s=duration_s)
    assert result.stages_reached >= 1, result
    assert result.n_ticks == round(duration_s * 60)  # cut short: the script was still at work


@pytest.mark.parametrize("side", ["left", "right"])
@pytest.mark.parametrize("u", [np.array([0.0, 1.0]), np.array([0.0, -1.0]), np.array([0.6, -0.8])])
def test_trailing_fingertips_lag_behind_the_wrist_whichever_face_pushes(side, u):
    cfg = RelayConfig().push
    p = np.array([0.4, 0.05])
    R, dorsal = trailing_rotation(side, p, u, cfg)
    _, dorsal_letters = pusher_rotation(side, p, u, cfg)
    assert dorsal == dorsal_letters  # the same face pushes as for the letter blocks
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    fingers = R[:, 2]
    assert fingers[:2] @ u < 0  # the fingertips trail: the fingers point down and back against the push
    np.testing.assert_allclose(np.arccos(-fingers[2]), cfg.tilt_rad, atol=1e-9)
    assert (R[:2, 0] @ u < 0) == dorsal  # the pads face back when the back of the fingers pushes


def test_the_brick_push_is_lower_than_the_letter_push_and_delivers_past_the_rubrics_line():
    from spd_sim import RUBRICS

    cfg = RelayConfig()
    assert cfg.push.tip_z_m < PushConfig().tip_z_m < 0.015  # below the top of a 15 mm brick
    assert cfg.deliver_y_m[0] - cfg.deliver_done_m > RUBRICS["brick_relay"].DELIVER_M
