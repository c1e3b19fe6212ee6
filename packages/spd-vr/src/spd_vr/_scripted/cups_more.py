"""Cups, a second task: turn each mouth-down nest of three into a small pyramid (`cups_stack_two_threes`).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It reuses
the pyramid script's top claw, set-down and release (`spd_vr._scripted.cups`); each hand builds the
pyramid of its own nest, both at once.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from spd_vr._scripted.cups import (
    CLAW_YAW_RAD,
    CLAW_YAW_SPREAD_RAD,
    ROW_PITCH_M,
    SPEED_RANGE,
    CupGeometry,
    cup_geometry,
    cup_xyz,
    go_home,
    move_cup,
    nests,
    together,
)
from spd_vr._scripted.operator import Operator

ROW_TURN_RAD = (0.0, 0.5)
"""A small pyramid's bottom pair runs along world x turned this far outwards (away from the other nest)
[rad]: its second cup goes to the front or back of the nest, never towards the other hand's pyramid."""
RETRY_YAW_RAD = (0.0, 0.3)
"""The middle cup's claw yaw per try, off the plan's: a nest's middle cup that did not come up with the
first claws (`take_cup` tries three) is tried again from another angle."""
START_DELAY_S = (0.0, 1.0)
"""One hand (drawn from the seed) starts this much later [s]: the two hands do not move in lockstep."""


@dataclasses.dataclass(frozen=True)
class SmallPyramidPlan:
    """One hand's small pyramid: its nest's bottom cup stays, the top cup goes beside it (world (x, y, z)
    of its top centre at rest [m]), the middle cup onto the two."""

    side: str
    nest: list[str]
    """The nest, bottom cup first."""
    beside_m: np.ndarray
    """(3,) where the nest's top cup is set down: the bottom pair's second cup."""
    yaw_rad: float
    """The claw's finger yaw."""
    delay_s: float
    turn_sign: float
    """Which way a retry turns the claw (+1 or -1)."""


def small_pyramid_plans(op: Operator, geo: CupGeometry) -> list[SmallPyramidPlan]:
    """Per hand (right, left), the pyramid of the nest on its side; pair direction, its end (front or back),
    claw yaw and start delay from the seed."""
    rng = op.rng
    stacks = sorted(nests(op, geo), key=lambda g: cup_xyz(op, g[0])[1])  # right (-y) first
    if len(stacks) != 2 or any(len(g) != 3 for g in stacks):
        raise ValueError(f"the small-pyramids script needs two nests of three cups, found {stacks}")
    late = ("right", "left")[int(rng.integers(2))]
    plans = []
    for side, nest in zip(("right", "left"), stacks, strict=True):
        out = 1.0 if side == "left" else -1.0
        turn = float(rng.uniform(*ROW_TURN_RAD))
        sign = 1.0 if rng.random() < 0.5 else -1.0  # front or back of the nest
        u = np.array([sign * np.cos(turn), out * np.sin(turn), 0.0])
        beside = cup_xyz(op, nest[0]) + float(rng.uniform(*ROW_PITCH_M)) * u
        yaw = -out * CLAW_YAW_RAD + float(rng.uniform(-CLAW_YAW_SPREAD_RAD, CLAW_YAW_SPREAD_RAD))
        delay = float(rng.uniform(*START_DELAY_S)) if side == late else 0.0
        turn_sign = 1.0 if rng.random() < 0.5 else -1.0
        plans.append(SmallPyramidPlan(side, nest, beside, yaw, delay, turn_sign))
    return plans


def nested_on(op: Operator, geo: CupGeometry, name: str, under: str) -> bool:
    """Whether cup `name` sits nested on cup `under` (within a top radius across, less than a level up)."""
    d = cup_xyz(op, name) - cup_xyz(op, under)
    return bool(np.linalg.norm(d[:2]) < geo.top_radius_m and 0.0 < d[2] < geo.level_m)


def cups_two_pyramids(op: Operator) -> Iterator[None]:
    """Each hand turns the nest on its side into a small pyramid (rubric `cup_pyramids_of_three`, 8 points:
    2 nests apart, 6 cups): the nest's bottom cup stays; the top cup goes beside it (front or back, turned
    outwards; the bottom pair), the middle cup onto the pair. Both hands work at once, each with the pyramid
    script's top claw and slow set-down (`spd_vr._scripted.cups.move_cup`); a pair that did not stand stops
    that hand's pyramid."""
    geo = cup_geometry(op)
    speed = float(op.rng.uniform(*SPEED_RANGE))

    def build(plan: SmallPyramidPlan) -> Iterator[None]:
        yield from op.wait(plan.delay_s)
        bottom, middle, top = plan.nest
        ok = yield from move_cup(op, plan.side, geo, top, plan.beside_m, speed, plan.yaw_rad)

        def on_pair() -> np.ndarray:
            return 0.5 * (cup_xyz(op, bottom) + cup_xyz(op, top)) + [0.0, 0.0, geo.level_m]

        for turn in RETRY_YAW_RAD if ok else ():
            if not nested_on(op, geo, middle, bottom):  # taken (set down or dropped): nothing to retry
                break
            yield from move_cup(
                op, plan.side, geo, middle, on_pair, speed, plan.yaw_rad + plan.turn_sign * turn
            )
        yield from go_home(op, plan.side, speed)

    yield from together(*(build(p) for p in small_pyramid_plans(op, geo)))
    yield from op.wait(0.5)
