"""Bottles: stand a bottle upright on the round mark on the table (`bottles_stand_on_mark`).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It reuses
the bottle operator's two-palm clamp (`spd_vr._scripted.bottles`: `choose_bottle`, `clamp_bottle`,
`let_go_above`) and chooses from the episode seed (`op.rng`) how high the bottle is carried, how far the
palms back off on release, the pauses and the pace.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Generator, Iterator

import numpy as np

from spd_vr._scripted.bottles import BottleGrasp, choose_bottle, clamp_bottle, clamp_rotation, let_go_above
from spd_vr._scripted.operator import Operator

SIDES = ("left", "right")


@dataclasses.dataclass(frozen=True)
class MarkPlan:
    """Ranges the operator draws its choices from [m, s-scale], and its retry budget."""

    lift_m: tuple[float, float] = (0.14, 0.2)
    """How far the hands rise before carrying the bottle (they lag under its load: the bottle rises less;
    the rubric's lift is 5 cm of its centre)."""
    untilt_rad: tuple[float, float] = (0.5, 0.75)
    """While carried, both hands' fingers come up this much towards level (about the palms' normal)."""
    speed: tuple[float, float] = (0.9, 1.2)
    """Duration scale of every move (larger is slower)."""
    release_m: tuple[float, float] = (0.035, 0.05)
    """How far each palm backs off the body when letting go."""
    lifted_frac: float = 0.4
    """The clamp lifted the bottle when its underside rose this fraction of the hands' lift."""
    looks: int = 3
    """Corrections of the carry by where the bottle is seen to be (it shifts in the clamp)."""
    max_attempts: int = 4
    carry_m_per_s: float = 0.1
    carry_squeeze_m: float = 0.01
    lead_squeeze_m: float = 0.015
    """Carrying sideways, the palm that leads (moving away from the bottle) targets this much further in."""
    """For the carry each palm's target moves this much further into the bottle (released before letting go)."""
    """Carry pace: the first carry move lasts 1 s plus the distance over this [m/s] (times the speed)."""
    """Bottles tried in turn while the clamp fails to lift one."""


def bottle_on_mark(
    op: Operator, plan: MarkPlan = MarkPlan(), grasp: BottleGrasp = BottleGrasp()
) -> Iterator[None]:
    """Clamp a bottle between both palms, lift it, carry it over the mark, set it down and let go.

    The bottle is the one both hands get at best, nearest the mark (`choose_bottle`); when the clamp does not lift it the
    hands open, rise and the next one is tried.
    """
    rng = op.rng
    speed = float(rng.uniform(*plan.speed))
    lift = float(rng.uniform(*plan.lift_m))
    release = float(rng.uniform(*plan.release_m))
    untilt = float(rng.uniform(*plan.untilt_rad))
    yield from op.wait(float(rng.uniform(0.0, 0.5)))
    from spd_sim.assets import bottles

    mark_xy = op.body_pose(bottles.MARK_NAME)[0][:2]
    tried: tuple[str, ...] = ()
    for _ in range(plan.max_attempts):
        name = choose_bottle(op, exclude=tried, near_xy_m=mark_xy) or choose_bottle(
            op, exclude=tried[-1:], near_xy_m=mark_xy
        )
        if name is None:
            return
        outcome = yield from clamp_to_mark(op, plan, grasp, name, speed, lift, release, untilt)
        if outcome == "placed":
            return
        if outcome == "not lifted":
            tried += (name,)  # a bottle dropped on the way stands nearer the mark: it may be taken again


def clamp_to_mark(
    op: Operator,
    plan: MarkPlan,
    grasp: BottleGrasp,
    name: str,
    speed: float,
    lift_m: float,
    release_m: float,
    untilt_rad: float,
) -> Generator[None, None, str]:
    """One attempt on bottle `name`; returns "placed" (set down on the mark and let go), "dropped" (it left
    the clamp on the way) or "not lifted"; after the last two the hands are open, above the bottles."""
    from spd_sim import hands_touching
    from spd_sim.assets import bottles

    mark_xy, _ = op.body_pose(bottles.MARK_NAME)
    hold = yield from clamp_bottle(op, grasp, name, speed)
    z0 = op.body_pose(name)[0][2]
    # Lift and turn the clamp as one about the palms' normal, fingers up towards level (as the toss does:
    # the palms then carry the bottle rather than slide on it); turned back before it is set down.
    R_clamp = {s: clamp_rotation(s, hold.tilt_rad[s]) for s in SIDES}
    R_carry = {s: clamp_rotation(s, hold.tilt_rad[s] - untilt_rad) for s in SIDES}
    yield from op.move_both(
        {s: (op.target[s].p_world_m + [0.0, 0.0, lift_m], R_carry[s], None) for s in SIDES}, 1.2 * speed
    )
    yield from op.wait(0.2)
    if op.body_pose(name)[0][2] - z0 < plan.lifted_frac * lift_m:  # it slipped out
        yield from let_go_above(op, hold, speed)
        return "not lifted"
    # Slowly (a fast sideways carry shakes the bottle out of the clamp): 1 s plus 1 s per carry_m_per_s,
    # watching the hands (the arms sag far out); then upright again above the mark, and corrections by
    # where the bottle is seen to be (it shifts in the clamp).
    for s in SIDES:
        op.correction[s] = np.zeros(3)
        op.servo[s] = True
    # Hold tighter for the carry: each palm's target a little further inside the body.
    yield from op.move_both(
        {s: (op.target[s].p_world_m + plan.carry_squeeze_m * hold.normal[s], None, None) for s in SIDES},
        0.3 * speed,
    )
    error = np.array([*(mark_xy[:2] - op.body_pose(name)[0][:2]), 0.0])
    duration = (1.0 + float(np.linalg.norm(error)) / plan.carry_m_per_s) * speed
    # Sideways (along the palms' normals) the leading palm moves away from the bottle: its target goes
    # `lead_squeeze_m` further in, so its lag under the load does not open a gap.
    lead = {s: plan.lead_squeeze_m * float(error @ hold.normal[s] < 0.0) * hold.normal[s] for s in SIDES}
    yield from op.move_both(
        {s: (op.target[s].p_world_m + error + lead[s], None, None) for s in SIDES}, duration
    )
    yield from op.move_both({s: (None, R_clamp[s], None) for s in SIDES}, 0.8 * speed)
    yield from op.wait(0.2)
    if hands_touching(op.scene, name) != set(SIDES):  # it fell out of the clamp on the way
        yield from let_go_above(op, hold, speed)
        return "dropped"
    for _ in range(plan.looks):
        error = np.array([*(mark_xy[:2] - op.body_pose(name)[0][:2]), 0.0])
        yield from op.move_both({s: (op.target[s].p_world_m + error, None, None) for s in SIDES}, 0.6 * speed)
        yield from op.wait(0.2)
    down = op.body_pose(name)[0][2] - 0.003
    yield from op.move_both(
        {s: (op.target[s].p_world_m - [0.0, 0.0, down], None, None) for s in SIDES}, 1.0 * speed
    )
    yield from op.wait(0.3)
    back = release_m + plan.carry_squeeze_m
    yield from op.move_both(
        {s: (op.target[s].p_world_m - back * hold.normal[s], None, None) for s in SIDES}, 0.6 * speed
    )
    yield from let_go_above(op, hold, speed)
    yield from op.wait(0.5)
    return "placed"
