"""Mugs: move the mug to the other side of the table and set it down upright (`mugs_move_across`).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It reuses
the mug operator's top claw (`spd_vr._scripted.mugs`: `claw_take`, `set_down`) and chooses from the episode
seed (`op.rng`) the hand where both can reach, the order of the claws, where on the other side the mug
goes, how high it is carried and the pace.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from spd_vr._scripted.mugs import CLAW_TRIES, _mug_view, claw_plan, claw_take, set_down
from spd_vr._scripted.operator import SIDES, Operator


@dataclasses.dataclass(frozen=True)
class AcrossPlan:
    """Ranges the operator draws its choices from [m, s-scale]; spot = the mug's underside centre."""

    spot_x_m: tuple[float, float] = (0.30, 0.38)
    """World x of the set-down spot (reach is best between the hands' home and the mug tree)."""
    spot_out_m: tuple[float, float] = (0.10, 0.15)
    """Its distance past the midline on the other side (world |y|; the rubric asks for more than 5 cm)."""
    carry_bottom_z_m: tuple[float, float] = (0.09, 0.14)
    """Height of the mug's underside while it is carried across."""
    speed: tuple[float, float] = (0.85, 1.2)
    """Duration scale of every move (larger is slower)."""
    either_hand_m: float = 0.05
    """A hand is drawn at random when the two hands' claws lie within this of equally far inwards."""


def mug_across(op: Operator, plan: AcrossPlan = AcrossPlan()) -> Iterator[None]:
    """Take the mug in a top claw (the hand on its side, or either near the midline), lift it, carry it
    across the midline to a drawn spot on the other side, set it down upright, let go and go home.

    The claws are tried in a drawn order (the first one that lifts the mug is kept); if none lifts it the
    episode ends with the mug on its own side.
    """
    rng = op.rng
    mug = _mug_view(op)
    p_mug, _ = op.body_pose(mug.body)
    inward = {s: abs(claw_plan(op, s, mug, CLAW_TRIES[0])[0][1] - op.home[s].p_world_m[1]) for s in SIDES}
    if abs(inward["left"] - inward["right"]) < plan.either_hand_m:
        side = SIDES[int(rng.integers(2))]
    else:
        side = min(SIDES, key=inward.__getitem__)
    order = rng.permutation(len(CLAW_TRIES))
    tries = tuple(CLAW_TRIES[int(k)] for k in order)
    speed = float(rng.uniform(*plan.speed))
    other = -1.0 if p_mug[1] >= 0.0 else 1.0  # the other side's sign of world y (the rubric's convention)
    spot = np.array([rng.uniform(*plan.spot_x_m), other * rng.uniform(*plan.spot_out_m), 0.0])
    carry_z = float(rng.uniform(*plan.carry_bottom_z_m))
    yield from op.wait(float(rng.uniform(0.0, 0.5)))  # a human looks before reaching
    if (yield from claw_take(op, side, mug, speed, tries)):
        yield from set_down(op, mug, side, spot, speed, carry_bottom_z_m=carry_z)
    yield from op.wait(0.5)
