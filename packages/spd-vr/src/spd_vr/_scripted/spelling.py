"""Spelling blocks: slide the word's first letter onto the mark where the word starts.

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from spd_sim.rates import CONTROL_DT_S
from spd_vr._scripted.operator import Operator, hand_shape, rot_axis

Z_DOWN = np.array([0.0, 0.0, -1.0])
ARM_BASE_XY_M = {"left": np.array([0.0, 0.3]), "right": np.array([0.0, -0.3])}
"""Where each arm stands on the table (world xy of its first link), to tell pushing out from pulling in."""


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """How the flat hand pushes a block along the table (lengths in m, speeds in m/s, world frame)."""

    tip_z_m: float = 0.012
    """Height of the servoed middle fingertip above the table while pushing."""
    gap_m: float = 0.025
    """Clearance between the fingertips and the block's near face where the hand sets down."""
    speed_m_s: float = 0.07
    """Feed-forward speed of the pusher target along the push direction."""
    lead_m: float = 0.025
    """How far the pusher target may run ahead of the block's near face (the hand lags its target)."""
    stop_m: float = 0.006
    """Stop pushing once the block centre is this close to the mark along the push direction."""
    done_m: float = 0.015
    """No further push once the block centre is this close to the mark."""
    max_pushes: int = 5
    max_push_s: float = 6.0
    """Longest single push."""
    turn_rate: float = 0.08
    """Per-tick low-pass fraction of the push direction towards the block -> mark line (steering)."""
    tilt_rad: float = 0.5
    """Fingertips reach out this far from straight down (away from the arm) on pushes out and pulls in."""
    dorsal_above: float = 0.3
    """Push with the back of the fingers when the push points out from the arm by more than this cosine."""
    switch_margin: float = 0.35
    """Hysteresis on `dorsal_above` against turning the hand over between pushes (a half turn of the wrist
    that the arm may not follow)."""


def push_rotation(u_xy: np.ndarray, tilt_rad: float = 0.0) -> np.ndarray:
    """Wrist frame (columns x volar, y, z along the fingers) for a flat hand pushing along `u_xy`.

    Fingers point down and the pads face the push direction; `tilt_rad` > 0 swings the fingertips away
    from the push direction (fingers reaching back down, the wrist ahead of the tips), < 0 towards it.
    """
    u = np.array([u_xy[0], u_xy[1], 0.0]) / np.linalg.norm(u_xy)
    R = np.stack([u, np.cross(Z_DOWN, u), Z_DOWN], axis=1)
    if tilt_rad == 0.0:
        return R
    return rot_axis(R[:, 1], -tilt_rad) @ R


def pusher_rotation(
    side: str, p_block_xy_m: np.ndarray, u_xy: np.ndarray, cfg: PushConfig, dorsal_before: bool | None = None
) -> tuple[np.ndarray, bool]:
    """Wrist orientation of `side`'s flat hand pushing a block at `p_block_xy_m` along `u_xy`, and whether
    the back of the fingers pushes.

    Out from the arm (away from its base) the back of the fingers pushes, and in towards it the pads pull,
    in both cases with the fingertips reaching out ahead of the wrist (`tilt_rad` times how much the push
    points along the arm; a straight-down hand would need the arm folded or stretched past its reach);
    sideways the pads push with the fingers straight down. `dorsal_before` (the last push's choice) keeps
    the hand as it was unless the push direction is clearly past `dorsal_above` (`switch_margin`).
    """
    out = p_block_xy_m - ARM_BASE_XY_M[side]
    c = float(u_xy @ out / np.linalg.norm(out))
    threshold = cfg.dorsal_above
    if dorsal_before is not None:
        threshold += -cfg.switch_margin if dorsal_before else cfg.switch_margin
    if c > threshold:
        return push_rotation(-u_xy, cfg.tilt_rad * max(c, 0.0)), True
    return push_rotation(u_xy, cfg.tilt_rad * max(-c, 0.0)), False


def spelling_first_letter(op: Operator, cfg: PushConfig | None = None) -> Iterator[None]:
    """Slide the word's first letter onto the mark where the word starts, with the flat fingers.

    Finds the block of the word's first letter; holds the hand flat with the fingers pointing down and the
    finger pads facing the push direction (a 6 cm wide pusher, so the block cannot turn away as it does
    under one fingertip); sets the fingertips down behind the block (the side away from the mark) and pushes
    it towards the mark, watching it: the pusher follows the block's line to the mark (so a drifting block
    is steered back) and stops when the block reaches the mark. Looks again: while the block is off the
    mark, lifts, re-plans from where the block is and pushes again; then lifts away.
    """
    from spd_sim import SpellingFirstLetter

    cfg = cfg or PushConfig()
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
    yield from _slide_onto(op, side, block.body, edge, mark, cfg, speed)
    yield from _clear(op, side, speed)  # clear of the block before the end
    yield from op.wait(0.5)


def _slide_onto(
    op: Operator,
    side: str,
    body: str,
    edge_m: float,
    target_xy_m: np.ndarray,
    cfg: PushConfig,
    speed: float,
    done_m: float | None = None,
    dorsal: bool | None = None,
    rotation=pusher_rotation,
) -> Iterator[None]:
    """Push `body` until its centre is within `done_m` (default `cfg.done_m`) of `target_xy_m`, up to
    `cfg.max_pushes` pushes: each sets the flat hand down behind the block (the side away from the target),
    pushes (`_push_to`), backs off and lifts; returns the last push's `dorsal` choice. `side`'s point is
    servoed and the hand flat already. `rotation` (`pusher_rotation`'s signature) orients the hand."""
    done_m = cfg.done_m if done_m is None else done_m
    z_tip = np.array([0.0, 0.0, cfg.tip_z_m])
    for attempt in range(cfg.max_pushes):
        p_block = op.body_pose(body)[0][:2]
        d = target_xy_m - p_block
        dist = float(np.linalg.norm(d))
        if dist < done_m:
            break
        u = d / dist
        R, dorsal = rotation(side, p_block, u, cfg, dorsal)
        behind = np.array([*(p_block - u * (edge_m / 2 + cfg.gap_m)), 0.0]) + z_tip
        yield from op.move(
            side,
            (1.5 if attempt == 0 else 1.0) * speed,
            p_world_m=behind + [0.0, 0.0, edge_m + 0.06],
            R_world=R,
        )
        yield from op.move(side, 0.8 * speed, p_world_m=behind)
        u = yield from _push_to(op, side, body, target_xy_m, edge_m, u, cfg, R)
        yield from op.wait(0.2)
        back = op.target[side].p_world_m - 0.02 * np.array([*u, 0.0])
        yield from op.move(side, 0.3 * speed, p_world_m=back)
        yield from op.move(side, 0.5 * speed, p_world_m=back + [0.0, 0.0, edge_m + 0.05])
    return dorsal


def _push_to(
    op: Operator,
    side: str,
    body: str,
    mark_xy_m: np.ndarray,
    edge_m: float,
    u: np.ndarray,
    cfg: PushConfig,
    R0: np.ndarray,
) -> Iterator[None]:
    """Push `body` towards `mark_xy_m` with `side`'s flat hand, which sits behind it; returns the last
    push direction (xy unit vector).

    Per tick the pusher target advances along the push direction, stays on the line through the block's
    centre (so the block is steered back when it drifts sideways) and at most `lead_m` past the block's
    near face; the direction turns slowly towards the block -> mark line.
    """
    t = op.target[side]
    P = t.p_world_m[:2].copy()
    u0 = u.copy()
    half = edge_m / 2
    for _ in range(round(cfg.max_push_s / CONTROL_DT_S)):
        pb = op.body_pose(body)[0][:2]
        d = mark_xy_m - pb
        remaining = float(d @ u)
        if remaining < cfg.stop_m:
            break
        if np.linalg.norm(d) > 0.02:
            u = u + cfg.turn_rate * (d / np.linalg.norm(d) - u)
            u = u / np.linalg.norm(u)
        along = float((P - pb) @ u) + cfg.speed_m_s * CONTROL_DT_S
        along = min(along, -half + cfg.lead_m)
        P = pb + u * along
        t.p_world_m = np.array([P[0], P[1], cfg.tip_z_m])
        c, s_ = float(u0 @ u), float(u0[0] * u[1] - u0[1] * u[0])
        t.R_world = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]]) @ R0
        yield
    return u


@dataclasses.dataclass(frozen=True)
class WordConfig:
    """How the word script stages each letter before the last push into its slot (lengths in m)."""

    push: PushConfig = PushConfig()
    stage_m: float = 0.1
    """Each letter first goes this far from its slot across the row (on the side it lies on), then the last
    push runs across the row into the slot, so no letter slides along the row past its placed neighbours."""
    stage_done_m: float = 0.03
    """Close enough to the staging point to start the last push."""
    clearance_m: float = 0.055
    """A letter goes straight to its slot when its path (centre line) and the pusher's set-down point pass
    placed slots this far off."""
    done_m: float = 0.02
    """A letter this close to its slot is left there (the rubric's tolerance is 4 cm)."""
    near_m: float = 0.045
    """A letter this close to its slot is pushed straight in (a short push, whatever lies near)."""


def spelling_word(op: Operator, cfg: WordConfig | None = None) -> Iterator[None]:
    """Spell the whole word: each letter slid into its slot of `SpellingWord` with the flat-hand push.

    Letters go in word order (left to right as seen from the robot), except that the next one is the first
    left that may go straight to its slot, its path and the pusher's set-down point clear of the slots
    placed so far (`_next_letter`). One that may not (every letter left would pass a placed one) goes first
    to a staging point `stage_m` across the row from its slot (on the robot's side of the row if it lies
    nearer than the row, else beyond it) and is then pushed across the row into the slot, so no letter
    slides along the row past placed ones. The hand on the side of the path's midpoint pushes (the
    right-hand side for the last push into a slot right of the first); a hand lifts and moves out to its
    own side before the other one comes in. Letter i is the scene's block i (it builds the word first).
    """
    from spd_sim import SpellingWord

    cfg = cfg or WordConfig()
    rubric = SpellingWord(op.scene)
    rng = op.rng
    speed = float(rng.uniform(0.9, 1.2))
    hand = PushingHand(op, speed)

    todo = list(range(len(rubric.word)))
    placed: list[np.ndarray] = []
    while todo:
        i = _next_letter(op, rubric.slots_xy_m, todo, placed, cfg)
        todo.remove(i)
        body = f"block_{i:02d}"
        edge = float(op.scene.sample.values[f"{body}/edge_m"])
        slot = rubric.slots_xy_m[i]
        p_block = op.body_pose(body)[0][:2]
        placed.append(slot)
        if float(np.linalg.norm(p_block - slot)) <= cfg.done_m:
            continue
        if _direct(p_block, slot, placed[:-1], edge, cfg):
            mid_y = 0.5 * (p_block[1] + slot[1])
            yield from hand.take("left" if mid_y > 0.0 else "right")
            yield from _slide_onto(op, hand.side, body, edge, slot, cfg.push, speed, done_m=cfg.done_m)
            continue
        across = -1.0 if p_block[0] < slot[0] else 1.0
        stage = slot + np.array([across * cfg.stage_m, 0.0])
        mid_y = 0.5 * (p_block[1] + stage[1])
        yield from hand.take("left" if mid_y > 0.0 else "right")
        yield from _slide_onto(op, hand.side, body, edge, stage, cfg.push, speed, done_m=cfg.stage_done_m)
        yield from hand.take("left" if slot[1] > 0.0 else "right")
        yield from _slide_onto(op, hand.side, body, edge, slot, cfg.push, speed, done_m=cfg.done_m)
    yield from hand.release()
    yield from op.wait(0.5)


def _direct(
    p_block_xy_m: np.ndarray, slot_xy_m: np.ndarray, placed: list[np.ndarray], edge_m: float, cfg: WordConfig
) -> bool:
    """Whether a block at `p_block_xy_m` may go straight to its slot: it lies near it, or its path and the
    pusher's set-down point behind it pass every placed slot `cfg.clearance_m` away."""
    d = slot_xy_m - p_block_xy_m
    dist = float(np.linalg.norm(d))
    if dist < cfg.near_m:
        return True
    behind = p_block_xy_m - d / dist * (edge_m / 2 + cfg.push.gap_m)
    return _clear_of(p_block_xy_m, slot_xy_m, placed, cfg.clearance_m) and _clear_of(
        behind, behind, placed, cfg.clearance_m
    )


def _next_letter(
    op: Operator, slots_xy_m: list[np.ndarray], todo: list[int], placed: list[np.ndarray], cfg: WordConfig
) -> int:
    """The letter to place next: the first left (in word order) that may go straight to its slot (none
    crosses a placed letter), else the first left (it will be staged across the row)."""
    for i in todo:
        body = f"block_{i:02d}"
        p = op.body_pose(body)[0][:2]
        edge = float(op.scene.sample.values[f"{body}/edge_m"])
        if _direct(p, slots_xy_m[i], placed, edge, cfg):
            return i
    return todo[0]


def _clear_of(
    a_xy_m: np.ndarray, b_xy_m: np.ndarray, points_xy_m: list[np.ndarray], clearance_m: float
) -> bool:
    """Whether the segment a -> b passes every point at least `clearance_m` away (xy, m)."""
    ab = b_xy_m - a_xy_m
    for p in points_xy_m:
        t = float(np.clip((p - a_xy_m) @ ab / max(float(ab @ ab), 1e-12), 0.0, 1.0))
        if float(np.linalg.norm(a_xy_m + t * ab - p)) < clearance_m:
            return False
    return True


class PushingHand:
    """The one hand that pushes blocks (the word scripts push with one hand at a time): `take(side)` clears
    the other hand away first, then readies `side` (flat fingers, thumb in, the servo on the middle
    fingertip); `release()` clears the active hand at the end."""

    def __init__(self, op: Operator, speed: float):
        self.op, self.speed = op, speed
        self.side: str | None = None

    def take(self, side: str) -> Iterator[None]:
        if self.side == side:
            return
        if self.side is not None:
            yield from _clear(self.op, self.side, self.speed)
        yield from self.op.move(side, 0.5 * self.speed, shape=hand_shape(side, rest=0.0, thumb=0.6))
        self.op.set_point(side, self.op.point_offset(side, self.op.fingertip(side, "middle")))
        self.op.servo[side] = True
        self.side = side

    def release(self) -> Iterator[None]:
        if self.side is not None:
            yield from _clear(self.op, self.side, self.speed)


def _clear(op: Operator, side: str, speed: float) -> Iterator[None]:
    """Lift `side`'s hand clear of the blocks and move it out to its own side; stop servoing it."""
    away = op.target[side].p_world_m.copy()
    away[2] = 0.2
    yield from op.move(side, 0.6 * speed, p_world_m=away)
    away[1] += 0.1 if side == "left" else -0.1
    yield from op.move(side, 0.6 * speed, p_world_m=away)
    op.servo[side] = False
