"""Spelling blocks: slide the word's first letter onto the mark where the word starts.

An operator script (see `spd_vr.scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from spd_vr.scripted.operator import Operator, hand_shape


def spelling_first_letter(op: Operator) -> Iterator[None]:
    """Slide the word's first letter onto the mark where the word starts, with the flat fingers.

    Finds the block of the word's first letter; holds the hand flat with the fingers pointing down and the
    finger pads facing the push direction (a 6 cm wide pusher, so the block cannot turn away as it does
    under one fingertip); sets the fingertips down behind the block (the side away from the mark) and pushes
    it along the straight line to the mark. Looks again: while the block is more than 2.5 cm off the mark,
    lifts, re-plans from where the block is and pushes again (at most 3 pushes); then lifts away.
    """
    from spd_sim.rubrics import SpellingFirstLetter

    rng = op.rng
    word = str(op.scene.sample.values["spelling/word"])
    block = next(o for o in op.scene.objects if o.kind == f"block_{word[0]}")
    edge = float(op.scene.sample.values[f"{block.body}/edge_m"])
    mark = SpellingFirstLetter.MARK_XY_M
    side = "left" if op.body_pose(block.body)[0][1] > 0 else "right"
    flat = hand_shape(side, rest=0.0, thumb=0.6)
    speed = float(rng.uniform(0.9, 1.2))
    yield from op.move(side, 0.5 * speed, shape=flat)
    op.set_point(side, op.point_offset(side, op.fingertip(side, "middle")))
    op.servo[side] = True
    tip_z = 0.012
    z_down = np.array([0.0, 0.0, -1.0])
    for attempt in range(3):
        p_block, _ = op.body_pose(block.body)
        d = mark - p_block[:2]
        dist = float(np.linalg.norm(d))
        if dist < 0.025:
            break
        u = np.array([*(d / dist), 0.0])
        R = np.stack([u, np.cross(z_down, u), z_down], axis=1)  # columns: volar = u, fingers down
        behind = np.array([*p_block[:2], tip_z]) - u * (edge / 2 + 0.025)
        yield from op.move(
            side,
            (1.5 if attempt == 0 else 1.0) * speed,
            p_world_m=behind + [0.0, 0.0, edge + 0.06],
            R_world=R,
        )
        yield from op.move(side, 0.8 * speed, p_world_m=behind)
        goal = np.array([*mark, tip_z]) - u * (edge / 2 + 0.012)
        yield from op.move(side, max(1.0, dist / 0.07) * speed, p_world_m=goal)
        yield from op.wait(0.2)
        yield from op.move(side, 0.6 * speed, p_world_m=goal - 0.03 * u + [0.0, 0.0, edge + 0.05])
    op.servo[side] = False
    yield from op.wait(0.4)
