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

from spd_vr._scripted.bottles import BottleGrasp, choose_bottle, clamp_bottle, let_go_above
from spd_vr._scripted.operator import Operator

SIDES = ("left", "right")


@dataclasses.dataclass(frozen=True)
class MarkPlan:
    """Ranges the operator draws its choices from [m, s-scale], and its retry budget."""

    lift_m: tuple[float, float] = (0.08, 0.12)
    """How far the clamp raises the bottle before carrying it (the rubric's lift is 5 cm of its centre)."""
    speed: tuple[float, float] = (0.9, 1.2)
    """Duration scale of every move (larger is slower)."""
    release_m: tuple[float, float] = (0.035, 0.05)
    """How far each palm backs off the body when letting go."""
    lifted_frac: float = 0.5
    """The clamp lifted the bottle when its underside rose this fraction of the lift."""
    looks: int = 3
    """Corrections of the carry by where the bottle is seen to be (it shifts in the clamp)."""
    max_attempts: int = 4
    carry_m_per_s: float = 0.1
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
        done = yield from clamp_to_mark(op, plan, grasp, name, speed, lift, release)
        if done:
            return
        tried += (name,)


def clamp_to_mark(
    op: Operator,
    plan: MarkPlan,
    grasp: BottleGrasp,
    name: str,
    speed: float,
    lift_m: float,
    release_m: float,
) -> Generator[None, None, bool]:
    """One attempt on bottle `name`: returns whether the clamp lifted it (then it was set down on the mark
    and let go) or not (then the hands are open, above the bottles)."""
    from spd_sim.assets import bottles

    mark_xy, _ = op.body_pose(bottles.MARK_NAME)
    hold = yield from clamp_bottle(op, grasp, name, speed)
    z0 = op.body_pose(name)[0][2]
    yield from op.move_both(
        {s: (op.target[s].p_world_m + [0.0, 0.0, lift_m], None, None) for s in SIDES}, 1.0 * speed
    )
    yield from op.wait(0.2)
    if op.body_pose(name)[0][2] - z0 < plan.lifted_frac * lift_m:  # it slipped out
        yield from let_go_above(op, hold, speed)
        return False
    # Slowly (a fast sideways carry shakes the bottle out of the clamp): 1 s plus 1 s per carry_m_per_s.
    distance = float(np.linalg.norm(mark_xy[:2] - op.body_pose(name)[0][:2]))
    duration = (1.0 + distance / plan.carry_m_per_s) * speed
    for _ in range(plan.looks):
        error = np.array([*(mark_xy[:2] - op.body_pose(name)[0][:2]), 0.0])
        yield from op.move_both({s: (op.target[s].p_world_m + error, None, None) for s in SIDES}, duration)
        yield from op.wait(0.2)
        duration = 0.5 * speed
    down = op.body_pose(name)[0][2] - 0.003
    yield from op.move_both(
        {s: (op.target[s].p_world_m - [0.0, 0.0, down], None, None) for s in SIDES}, 1.0 * speed
    )
    yield from op.wait(0.3)
    yield from op.move_both(
        {s: (op.target[s].p_world_m - release_m * hold.normal[s], None, None) for s in SIDES}, 0.6 * speed
    )
    yield from let_go_above(op, hold, speed)
    yield from op.wait(0.5)
    return True
