"""The spelling operator scripts: the first letter onto its mark (a recorded episode), the whole word into its slots."""

from __future__ import annotations

import numpy as np

from spd_vr._scripted.spelling import (
    PushConfig,
    WordConfig,
    _clear_of,
    _direct,
    push_rotation,
    pusher_rotation,
)

SEED = 0
"""The first letter lies close to the robot (x 0.26 m, left of the mark): the hand must push it out from the
arm, with the back of the fingers."""


def test_the_flat_hand_pushes_the_first_letter_onto_its_mark_and_records_a_valid_episode(tmp_path):
    from spd_data import read_sim_episode, validate_episode
    from spd_vr._scripted import run_scripted_episode

    result = run_scripted_episode("spelling_blocks_spelling", SEED, tmp_path)
    assert result.score == 2, result
    assert result.success
    summary = validate_episode(result.path)
    assert summary.kind == "sim"
    ep = read_sim_episode(result.path)
    assert ep.n_ticks == result.n_ticks
    contact = np.asarray(ep.contact)
    assert contact[:, 0].any()  # the left hand (the block lies left of the mark) touched it
    assert not contact[-1].any()  # released at the end


def test_push_rotation_faces_the_pads_along_the_push_with_the_fingers_down():
    u = np.array([0.6, -0.8])
    R = push_rotation(u)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    np.testing.assert_allclose(R[:, 0], [0.6, -0.8, 0.0], atol=1e-12)  # volar axis along the push
    np.testing.assert_allclose(R[:, 2], [0.0, 0.0, -1.0], atol=1e-12)  # fingers straight down
    tilted = push_rotation(u, 0.5)
    np.testing.assert_allclose(tilted.T @ tilted, np.eye(3), atol=1e-12)
    assert tilted[:2, 2] @ u < 0  # a positive tilt swings the fingertips away from the push direction
    np.testing.assert_allclose(np.arccos(-tilted[2, 2]), 0.5, atol=1e-9)


def test_pushes_out_from_the_arm_use_the_back_of_the_fingers_and_pulls_in_the_pads():
    cfg = PushConfig()
    block = np.array([0.26, 0.1])
    R_out, dorsal_out = pusher_rotation("left", block, np.array([1.0, 0.0]), cfg)
    assert dorsal_out
    np.testing.assert_allclose(R_out.T @ R_out, np.eye(3), atol=1e-12)
    assert R_out[0, 0] < 0  # the pads face back towards the robot; the back of the fingers pushes out
    assert R_out[0, 2] > 0  # fingertips reach out ahead of the wrist
    R_in, dorsal_in = pusher_rotation("left", np.array([0.58, 0.1]), np.array([-1.0, 0.0]), cfg)
    assert not dorsal_in
    assert R_in[0, 0] < 0 and R_in[0, 2] > 0  # pads pull in, fingertips reach out beyond the block
    # Sideways towards the midline: the pads push, fingers straight down.
    R_side, dorsal_side = pusher_rotation("right", np.array([0.34, -0.2]), np.array([0.0, 1.0]), cfg)
    assert not dorsal_side
    np.testing.assert_allclose(R_side[:, 0], [0.0, 1.0, 0.0], atol=0.05)
    assert R_side[2, 2] < -0.99


def test_a_borderline_push_keeps_the_hand_as_the_last_push_had_it():
    cfg = PushConfig()
    block = np.array([0.26, 0.1])
    out = (block - np.array([0.0, 0.3])) / np.linalg.norm(block - np.array([0.0, 0.3]))
    a = np.arccos(cfg.dorsal_above + 0.1)  # out from the left arm by a cosine just past `dorsal_above`
    u = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) @ out
    assert pusher_rotation("left", block, u, cfg)[1]
    assert pusher_rotation("left", block, u, cfg, dorsal_before=True)[1]
    assert not pusher_rotation("left", block, u, cfg, dorsal_before=False)[1]


WORD_SEED = 3
"""MAP: M beyond the row on the left, A beyond it on the right, P near the robot on the far right; each
goes straight to its slot, left to right."""


def test_the_word_script_spells_the_whole_word_on_its_slots():
    from spd_sim import SpellingWord, make_rubric
    from spd_vr._scripted import run_scripted_episode
    from spd_vr._scripted.spelling import spelling_word

    rubrics: list[SpellingWord] = []

    def score(op, command):
        if not rubrics:
            rubrics.append(make_rubric("spelling_word", op.scene))
        rubrics[0].update(op.scene)

    result = run_scripted_episode("spelling_blocks_spelling", WORD_SEED, script=spelling_word, on_tick=score)
    rubric = rubrics[0]
    assert rubric.word == "MAP"
    assert rubric.score == rubric.max_score == 3
    assert result.success  # the first letter's rubric agrees: same first slot


def test_a_letter_goes_straight_only_when_its_path_passes_the_placed_letters():
    cfg = WordConfig()
    slots = [np.array([0.34, 0.0]), np.array([0.34, -0.065]), np.array([0.34, -0.13])]
    # From beyond the row straight across into slot 1, between placed slots 0 and 2: clear.
    assert _direct(np.array([0.5, -0.065]), slots[1], [slots[0], slots[2]], 0.045, cfg)
    # From the left along the row into slot 1: it would pass placed slot 0.
    assert not _direct(np.array([0.34, 0.15]), slots[1], [slots[0]], 0.045, cfg)
    # ... unless nothing is placed yet, or the letter lies next to its slot already.
    assert _direct(np.array([0.34, 0.15]), slots[1], [], 0.045, cfg)
    assert _direct(slots[1] + [0.0, 0.03], slots[1], [slots[0]], 0.045, cfg)
    # The pusher sets down behind the block: a placed letter there blocks the straight push too.
    assert not _direct(np.array([0.34, -0.2]), np.array([0.45, -0.2]), [np.array([0.27, -0.2])], 0.045, cfg)
    assert _clear_of(np.array([0.0, 0.0]), np.array([1.0, 0.0]), [np.array([0.5, 0.06])], 0.055)
    assert not _clear_of(np.array([0.0, 0.0]), np.array([1.0, 0.0]), [np.array([0.5, 0.05])], 0.055)
