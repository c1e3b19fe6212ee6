"""Spelling blocks: sort the blocks by colour class, vowels left, consonants right
(`spelling_blocks_sort_vowels_consonants`).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter. Each block moves by
the first-letter script's closed-loop flat-hand push (`spd_vr._scripted.spelling`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from spd_vr._scripted.operator import Operator
from spd_vr._scripted.spelling import PushConfig, PushingHand, _slide_onto


@dataclasses.dataclass(frozen=True)
class SortConfig:
    """Where the sorting pushes take each block (world frame, lengths in m; the robot's left is +y)."""

    push: PushConfig = PushConfig()
    target_y_m: tuple[float, float] = (0.08, 0.12)
    """A block goes this far past the midline on its side (drawn per block; the rubric's margin is
    `SIDE_MARGIN_M`, 0.03)."""
    done_m: float = 0.035
    """A push is done this close to its target point (further on the block's side is as good)."""
    x_range_m: tuple[float, float] = (0.27, 0.57)
    """Targets stay within this x range (the flat hand reaches it)."""
    spacing_m: float = 0.075
    """A target keeps this far from every other block's centre (the target moves along x until it does)."""
    slack_m: float = 0.015
    """A block counts as sorted for the script once it lies this far past the rubric's margin."""
    max_moves: int = 12
    """At most this many blocks are moved (a block knocked back across counts again)."""


def spelling_sort(op: Operator, cfg: SortConfig | None = None) -> Iterator[None]:
    """Sort the blocks: vowels (warm colours) past the midline to the robot's left, consonants to its right.

    Looks at which blocks lie on the wrong side (or too near the midline); takes them one at a time, the
    vowels first, in an order drawn from the seed (nearest the midline first, farthest first, or shuffled); pushes each with
    the flat hand across to a free point `target_y_m` past the midline on its side (moved along x until no
    other block lies within `spacing_m`), the hand on the side of the path's middle doing the push (the
    other hand lifts and moves out first); looks again after every block (a push may knock another one
    across) until all are sorted; lifts clear.
    """
    from spd_sim import RUBRICS

    cfg = cfg or SortConfig()
    rubric = RUBRICS["sort_vowels_consonants"](op.scene)
    rng = op.rng
    speed = float(rng.uniform(0.9, 1.2))
    strategy = ("nearest", "farthest", "shuffled")[int(rng.integers(0, 3))]
    edge = {b: float(op.scene.sample.values[f"{b}/edge_m"]) for b in rubric.blocks}
    sign = dict(zip(rubric.blocks, rubric.side_sign, strict=True))
    hand = PushingHand(op, speed)

    def xy(b: str) -> np.ndarray:
        return op.body_pose(b)[0][:2]

    def wrong() -> list[str]:
        limit = rubric.SIDE_MARGIN_M + cfg.slack_m
        return [b for b in rubric.blocks if xy(b)[1] * sign[b] <= limit]

    for _ in range(cfg.max_moves):
        todo = wrong()
        if not todo:
            break
        vowels = [b for b in todo if sign[b] > 0]
        todo = vowels or todo  # the vowels first (the rubric's first stage), then the consonants
        if strategy == "nearest":
            body = min(todo, key=lambda b: abs(xy(b)[1]))
        elif strategy == "farthest":
            body = max(todo, key=lambda b: abs(xy(b)[1]))
        else:
            body = todo[int(rng.integers(0, len(todo)))]
        target = free_target(op, body, sign[body] * float(rng.uniform(*cfg.target_y_m)), rubric.blocks, cfg)
        mid_y = 0.5 * (xy(body)[1] + target[1])
        yield from hand.take("left" if mid_y > 0.0 else "right")
        yield from _slide_onto(op, hand.side, body, edge[body], target, cfg.push, speed, done_m=cfg.done_m)
    yield from hand.release()
    yield from op.wait(0.5)


def free_target(op: Operator, body: str, y_m: float, blocks: list[str], cfg: SortConfig) -> np.ndarray:
    """A point (x, `y_m`) for `body`: at its own x if no other block lies within `spacing_m` of it, else the
    nearest such x within `x_range_m` (1 cm steps); the clearest x when none is free."""
    x0 = float(np.clip(op.body_pose(body)[0][0], *cfg.x_range_m))
    others = np.array([op.body_pose(b)[0][:2] for b in blocks if b != body])
    xs = np.arange(cfg.x_range_m[0], cfg.x_range_m[1] + 1e-9, 0.01)
    xs = xs[np.argsort(np.abs(xs - x0), kind="stable")]
    points = np.stack([xs, np.full_like(xs, y_m)], axis=1)
    gaps = np.linalg.norm(points[:, None, :] - others[None, :, :], axis=2).min(axis=1)
    free = np.flatnonzero(gaps >= cfg.spacing_m)
    return points[free[0]] if len(free) else points[int(np.argmax(gaps))]
