"""Jenga, loose bricks: slide a brick across the table from one hand to the other (`jenga_slide_across`).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter. The pushes are the
spelling scene's closed-loop flat-hand pushes (`spd_vr._scripted.spelling`), on a brick lying flat.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from spd_vr._scripted.operator import Operator, hand_shape
from spd_vr._scripted.spelling import (
    PushConfig,
    _clear,
    _clear_of,
    _slide_onto,
    push_rotation,
    pusher_rotation,
)


@dataclasses.dataclass(frozen=True)
class RelayConfig:
    """How the two hands relay a brick across the midline (world y = 0); lengths in m, world frame."""

    push: PushConfig = PushConfig(tip_z_m=0.01, gap_m=0.02, stop_m=0.015, tilt_rad=0.3, lead_m=0.03)
    """The flat-hand push, the fingertips low enough for a 15 mm brick lying flat; `tilt_rad` trails the
    fingertips behind the wrist (`trailing_rotation`)."""
    handoff_y_m: tuple[float, float] = (0.0, 0.03)
    """Where the giver leaves the brick: this far past the midline on the taker's side (drawn per episode)."""
    handoff_done_m: float = 0.03
    """The giver's push is done this close to the hand-off point."""
    deliver_y_m: tuple[float, float] = (0.15, 0.17)
    """Where the taker leaves it: this far past the midline on its own side (drawn per episode; the rubric's
    `DELIVER_M` is 0.10)."""
    deliver_done_m: float = 0.045
    """The taker's push is done this close to the delivery point (a brick that slid on a little is left
    there: pushing it back would mean setting down beyond it, near the arm's base)."""
    drift_x_m: float = 0.025
    """The path may run slanted: the brick's x changes by up to this much per push (drawn per episode)."""
    x_range_m: tuple[float, float] = (0.28, 0.48)
    """Brick targets stay within this x range (both hands reach it with the flat hand)."""
    clearance_m: float = 0.07
    """A brick whose straight path passes every other brick this far off is preferred."""
    reach_y_m: float = 0.2
    reach_x_m: tuple[float, float] = (0.0, 0.5)
    """Bricks lying farther out than `reach_y_m` (near an arm's base) or outside `reach_x_m` (too far away)
    are taken only when no other is: the hand, fingers trailing, cannot set down behind them."""


def brick_extent_m(op: Operator, body: str, u_xy: np.ndarray) -> float:
    """The brick's extent [m] along the horizontal direction `u_xy` (its footprint's projection)."""
    from spd_sim.assets import jenga

    _, R = op.body_pose(body)
    length, width, _ = jenga.BRICK_SIZE_M
    u = np.array([*u_xy, 0.0]) / np.linalg.norm(u_xy)
    return float(abs(u @ R[:, 0]) * length + abs(u @ R[:, 1]) * width)


def trailing_rotation(
    side: str, p_xy_m: np.ndarray, u_xy: np.ndarray, cfg: PushConfig, dorsal_before: bool | None = None
) -> tuple[np.ndarray, bool]:
    """Like `pusher_rotation` (which face of the fingers pushes), but the fingertips trail `cfg.tilt_rad`
    behind the wrist: the fingers slope down and back onto the brick's near face and press a low brick onto
    the table instead of riding up over its edge (fingertips ahead, as for the tall letter blocks)."""
    _, dorsal = pusher_rotation(side, p_xy_m, u_xy, cfg, dorsal_before)
    if dorsal:
        return push_rotation(-u_xy, -cfg.tilt_rad), True
    return push_rotation(u_xy, cfg.tilt_rad), False


def jenga_slide_across(op: Operator, cfg: RelayConfig | None = None) -> Iterator[None]:
    """Slide a loose brick across the midline with a hand-over between the hands (rubric `brick_relay`).

    Chooses a brick (in a seed-shuffled order, the first within reach (`reach_y_m`, `reach_x_m`) whose path
    across passes the other bricks `clearance_m` off; failing that, within reach; then any); the hand on its side (the giver) sets its
    flat fingers down behind it and pushes it, watching it, to a hand-off point just past the midline,
    then lifts and moves out to its own side; the other hand (the taker) sets down behind the brick, now
    on the giver's side of it, and pushes it on to a point well inside its own side; lifts clear.
    Per episode: which brick, the hand-off and delivery points, a slanted or straight path, speeds and a
    pause before the taker comes in.
    """
    cfg = cfg or RelayConfig()
    rng = op.rng
    bricks = [o.body for o in op.scene.objects if o.body.startswith("brick_")]
    handoff = float(rng.uniform(*cfg.handoff_y_m))
    deliver = float(rng.uniform(*cfg.deliver_y_m))
    drift = float(rng.uniform(-cfg.drift_x_m, cfg.drift_x_m))
    speed = float(rng.uniform(0.9, 1.2))
    xy = {b: op.body_pose(b)[0][:2] for b in bricks}

    def path(b: str) -> tuple[np.ndarray, np.ndarray]:
        toward = -1.0 if xy[b][1] > 0.0 else 1.0
        x0 = float(np.clip(xy[b][0], *cfg.x_range_m))
        mid = np.array([np.clip(x0 + drift, *cfg.x_range_m), toward * handoff])
        end = np.array([np.clip(x0 + 2 * drift, *cfg.x_range_m), toward * deliver])
        return mid, end

    def clearance(b: str) -> float:
        _, end = path(b)
        others = [xy[o] for o in bricks if o != b]
        return min(
            (d for d in np.linspace(0.0, 0.2, 41) if not _clear_of(xy[b], end, others, d)), default=0.2
        )

    order = [bricks[i] for i in rng.permutation(len(bricks))]

    # Within reach first, then a clear path; ties go to the seed's order.
    def out_of_reach(b: str) -> bool:
        return abs(xy[b][1]) > cfg.reach_y_m or not cfg.reach_x_m[0] <= xy[b][0] <= cfg.reach_x_m[1]

    brick = min(order, key=lambda b: (out_of_reach(b), clearance(b) < cfg.clearance_m))
    mid, end = path(brick)
    giver = "left" if xy[brick][1] > 0.0 else "right"
    taker = "right" if giver == "left" else "left"

    for side, target, done_m in ((giver, mid, cfg.handoff_done_m), (taker, end, cfg.deliver_done_m)):
        yield from op.move(side, 0.5 * speed, shape=hand_shape(side, rest=0.0, thumb=0.6))
        op.set_point(side, op.point_offset(side, op.fingertip(side, "middle")))
        op.servo[side] = True
        p = op.body_pose(brick)[0][:2]
        u = (target - p) / max(float(np.linalg.norm(target - p)), 1e-6)
        extent = brick_extent_m(op, brick, u)
        yield from _slide_onto(
            op, side, brick, extent, target, cfg.push, speed, done_m=done_m, rotation=trailing_rotation
        )
        yield from _clear(op, side, speed)
        if side == giver:
            yield from op.wait(float(rng.uniform(0.1, 0.6)))
    yield from op.wait(0.5)
