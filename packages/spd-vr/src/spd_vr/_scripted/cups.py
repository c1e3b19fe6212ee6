"""Cups: take the two mouth-down nests of three apart and build the six cups into a pyramid (3, 2, 1).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Generator, Iterator

import numpy as np

from spd_vr._scripted.mugs import Claw, palm_down_frame, tips_shape
from spd_vr._scripted.operator import Operator, hand_shape, rot_axis


@dataclasses.dataclass(frozen=True)
class CupGeometry:
    """What the operator knows about the (identical) cups of the set, read off the scene [m]."""

    top_radius_m: float
    """Outer radius of a mouth-down cup at its top (the cup's bottom)."""
    slope: float
    """Wall radius grows this much per metre down from the top (mouth down)."""
    height_m: float
    level_m: float
    """A mouth-down cup's origin (the centre of its top) above what it stands on: one pyramid level."""

    def wall_radius_m(self, depth_m: float) -> float:
        """Outer wall radius `depth_m` below the top of a mouth-down cup."""
        return self.top_radius_m + self.slope * depth_m


def cup_geometry(op: Operator) -> CupGeometry:
    m = op.scene.model
    v = op.scene.sample.values
    name = cup_names(op)[0]
    lip = m.geom(f"{name}_lip_00")
    return CupGeometry(
        top_radius_m=float(m.geom(f"{name}_bottom").size[0]),
        slope=float(v["cups/slope"]),
        height_m=float(v["cups/height_m"]),
        level_m=float(lip.pos[2] + lip.size[0]),
    )


def cup_names(op: Operator) -> list[str]:
    return [o.body for o in op.scene.objects if o.body.startswith("cup_")]


def cup_xyz(op: Operator, name: str) -> np.ndarray:
    return op.body_pose(name)[0]


def mouth_down(op: Operator, name: str) -> bool:
    return bool(op.body_pose(name)[1][2, 2] < -0.9)


def nests(op: Operator, geo: CupGeometry) -> list[list[str]]:
    """The cups grouped by where they stand (world xy within one top radius), each group bottom first."""
    groups: list[list[str]] = []
    for name in sorted(cup_names(op), key=lambda n: cup_xyz(op, n)[2]):
        p = cup_xyz(op, name)
        for g in groups:
            if np.linalg.norm(cup_xyz(op, g[0])[:2] - p[:2]) < geo.top_radius_m:
                g.append(name)
                break
        else:
            groups.append([name])
    return groups


def together(*gens: Iterator[None]) -> Iterator[None]:
    """Run generators side by side, one tick each per tick (one per hand), until all are done."""
    live = list(gens)
    while live:
        still = []
        for g in live:
            try:
                next(g)
                still.append(g)
            except StopIteration:
                pass
        live = still
        if live:
            yield


def wait_until(op: Operator, cond: Callable[[], bool], timeout_s: float) -> Iterator[None]:
    for _ in op.wait(timeout_s):
        if cond():
            return
        yield


@dataclasses.dataclass(frozen=True)
class CupClawTry:
    """One way to take a mouth-down cup from above: hand pitch [rad] and finger / thumb depths below its top."""

    pitch_rad: float
    finger_depth_m: float
    thumb_depth_m: float


CLAW_TRIES = (CupClawTry(0.0, 0.025, 0.02), CupClawTry(0.1, 0.022, 0.02), CupClawTry(0.2, 0.028, 0.022))
TOP_CLEARANCE_M = 0.005
"""Palm surface above the cup's top."""
TIP_PAD_M = 0.009
"""A fingertip site (on the fingertip's axis) lies this far inside the pad's surface: the capsule radius."""
SQUEEZE_M = 0.004
"""Fingertip pads this far inside the wall: a light press. The walls are thin (1.8 mm): a fingertip pressed
deeper sinks through one and then hooks the cup (it comes up with the hand when let go) or grips the cup
nested inside it too."""
RELEASE_OPEN_M = 0.03
"""Letting go: fingertips move this far out from the wall, radially (a sideways thumb drags the cup over)."""
LIFTED_M = 0.03


def claw_plan(
    op: Operator, side: str, geo: CupGeometry, p_top: np.ndarray, yaw_rad: float, attempt: CupClawTry
) -> tuple[np.ndarray, np.ndarray, Claw]:
    """(wrist position, wrist orientation, Claw) of a top claw on a mouth-down cup whose top centre is at
    `p_top`, fingers at world yaw `yaw_rad` (thumb on the near wall, fingers on the far one)."""
    R0 = palm_down_frame(yaw_rad)
    R = rot_axis(R0[:, 1], attempt.pitch_rad) @ R0
    f = R0[:, 2]
    r = geo.wall_radius_m(attempt.finger_depth_m)
    claw = Claw(side, r, p_top, f, R0[:, 1], 0.0, attempt.finger_depth_m, attempt.thumb_depth_m)
    z_axis = min(0.105, 0.175 - 2 * r) + r
    knuckle_in_wrist = np.array([0.02, 0.0, 0.09])
    knuckle_world = p_top + np.array([0.0, 0.0, TOP_CLEARANCE_M]) - f * (z_axis - 0.09)
    return knuckle_world - R @ knuckle_in_wrist, R, claw


def take_cup(
    op: Operator, side: str, geo: CupGeometry, name: str, yaw_rad: float, speed: float, lift_to_z: float
) -> Generator[None, None, bool]:
    """Take the mouth-down cup `name` in a top claw and lift it until its top is at `lift_to_z`; returns
    whether it came up with the hand (trying `CLAW_TRIES` in turn)."""
    from spd_sim import hands_touching

    for attempt in CLAW_TRIES:
        if not mouth_down(op, name):
            return False
        p_top = cup_xyz(op, name)
        z0 = p_top[2]
        p_grasp, R, claw = claw_plan(op, side, geo, p_top, yaw_rad, attempt)
        op.correction[side] = np.zeros(3)
        op.set_point(side, np.zeros(3))
        op.servo[side] = True
        local = claw.local_tips(p_grasp, R, 0.0, open_m=TIP_PAD_M + 0.025)
        local[1:, 0] = 0.015
        yield from op.move(
            side, 1.1 * speed, p_world_m=p_grasp + [0, 0, 0.08], R_world=R, shape=tips_shape(side, local)
        )
        yield from op.move(side, 0.6 * speed, p_world_m=p_grasp + [0, 0, 0.02])
        yield from op.move(side, 0.4 * speed, p_world_m=p_grasp)
        yield from op.wait(0.2)
        yield from op.move(side, 0.3 * speed, shape=claw.shape(p_grasp, R, 0.0, open_m=TIP_PAD_M + 0.015))
        yield from op.move(side, 0.4 * speed, shape=claw.shape(p_grasp, R, SQUEEZE_M, open_m=TIP_PAD_M))
        yield from op.wait(0.1)
        up = max(lift_to_z - z0, 0.08)
        yield from op.move(side, 1.1 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, up])
        yield from op.wait(0.2)
        if cup_xyz(op, name)[2] > z0 + LIFTED_M and side in hands_touching(op.scene, name):
            return True
        yield from op.move(side, 0.4 * speed, shape=hand_shape(side, rest=0.0, thumb=0.2))
        yield from op.move(side, 0.6 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.03])
    return False


def place_cup(
    op: Operator, side: str, geo: CupGeometry, name: str, goal_m: np.ndarray, carry_z: float, speed: float
) -> Iterator[None]:
    """Carry the held cup so its top centre is over `goal_m` (x, y, z: where it should come to rest), lower it
    there, open the claw outwards and rise clear."""

    def bring(goal: np.ndarray, duration_s: float, max_looks: int, tol_m: float) -> Iterator[None]:
        """Move the hand by where the cup is from `goal`, and look again until it is within `tol_m`."""
        for _ in range(max_looks):
            err = goal - cup_xyz(op, name)
            if np.linalg.norm(err[:2]) < tol_m and abs(err[2]) < 0.01:
                return
            yield from op.move(side, duration_s, p_world_m=op.target[side].p_world_m + err)
            yield from op.wait(0.15)
            duration_s = 0.35 * speed

    above = np.array([goal_m[0], goal_m[1], carry_z])
    yield from bring(above, 1.2 * speed, 3, 0.015)
    yield from level_cup(op, side, name, speed, looks=1)
    yield from bring(goal_m + [0.0, 0.0, 0.05], 0.8 * speed, 2, 0.01)
    yield from bring(goal_m + [0.0, 0.0, 0.02], 0.4 * speed, 2, PLACE_TOL_M)
    yield from lower_onto(op, side, name, goal_m[2])
    yield from op.wait(0.2)
    yield from release(op, side, geo, name, speed)


def level_cup(op: Operator, side: str, name: str, speed: float, looks: int = 2) -> Iterator[None]:
    """Turn the hand so the held cup `name` hangs straight (mouth down): the arm cannot hold the palm level
    everywhere, and a cup set down tilted lands on one edge of its mouth and leans on its neighbours."""
    for _ in range(looks):
        up = -op.body_pose(name)[1][:, 2]  # the mouth-down cup's axis, mouth to top
        axis = np.cross(up, [0.0, 0.0, 1.0])
        s = float(np.linalg.norm(axis))
        if s < np.sin(np.radians(3.0)):
            return
        t = op.target[side]
        yield from op.move(
            side, 0.4 * speed, R_world=rot_axis(axis, float(np.arcsin(min(s, 1.0)))) @ t.R_world
        )
        yield from op.wait(0.2)


PLACE_TOL_M = 0.007
"""A carried cup is brought over its spot until its top centre is this close horizontally [m]."""
LOWER_M_S = 0.04
STALL_PUSH_M = 0.01
"""A cup that stops coming down counts as resting (on something higher than planned) only once the hand's
target is this far below its rest height: before that the hand may just be lagging."""
"""Speed of the hand's target while it sets a cup down [m/s]."""


def lower_onto(op: Operator, side: str, name: str, rest_z: float, timeout_s: float = 2.0) -> Iterator[None]:
    """Lower the held cup `name` slowly until its top is at `rest_z` (it stands on its support) or stops
    coming down; then hold the hand where it is, so it does not press the cup into the palm."""
    from spd_sim.rates import CONTROL_DT_S

    t = op.target[side]
    z_start = t.p_world_m[2]
    low = []
    for _ in op.wait(timeout_s):
        z = cup_xyz(op, name)[2]
        low.append(z)
        pushed = z_start - t.p_world_m[2] > z - rest_z + STALL_PUSH_M  # the target is past the rest height
        if z < rest_z + 0.002 or (pushed and low[-20] - z < 0.0005):
            break
        t.p_world_m = t.p_world_m + [0.0, 0.0, -LOWER_M_S * CONTROL_DT_S]
        yield
    p, R = op.wrist_pose(side)
    seen = p + R @ t.point_in_wrist_m
    t.p_world_m = np.array([t.p_world_m[0], t.p_world_m[1], seen[2]])


def release(op: Operator, side: str, geo: CupGeometry, name: str, speed: float) -> Iterator[None]:
    """Open the claw off the standing cup `name` and rise clear of it."""
    t = op.target[side]
    p_w = t.p_world_m - t.R_world @ t.point_in_wrist_m
    R0 = palm_down_frame(float(np.arctan2(t.R_world[1, 2], t.R_world[0, 2])))
    claw = Claw(side, geo.wall_radius_m(0.035), cup_xyz(op, name), R0[:, 2], R0[:, 1], 0.0, 0.035, 0.03)
    yield from op.move(
        side, 0.4 * speed, shape=claw.shape(p_w, t.R_world, 0.0, open_m=TIP_PAD_M + RELEASE_OPEN_M)
    )
    yield from op.wait(0.1)
    yield from op.move(side, 0.5 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.06])


def go_home(op: Operator, side: str, speed: float) -> Iterator[None]:
    home = op.home[side]
    op.servo[side] = False
    op.correction[side] = np.zeros(3)
    op.set_point(side, np.zeros(3))
    yield from op.move(side, 1.0 * speed, p_world_m=home.p_world_m, R_world=home.R_world, shape=home.shape)


@dataclasses.dataclass(frozen=True)
class PyramidPlan:
    """Where each cup goes: the anchor nest's bottom cup stays as the middle of the bottom row, which runs
    along world x through it; world (x, y, z) of each cup's top centre at rest [m]."""

    anchor: list[str]
    """The anchor nest, bottom cup first: its two upper cups become the row's ends."""
    other: list[str]
    """The other nest, bottom first: its upper cups go on the middle row, its bottom cup on top."""
    anchor_hand: str
    row_ends: tuple[np.ndarray, np.ndarray]
    """Bottom row ends, in the order the anchor hand places them."""
    middles: tuple[np.ndarray, np.ndarray]
    """Middle row, each over the anchor cup and one row end (same order)."""
    top: np.ndarray
    yaw_rad: dict[str, float]
    """Per hand: the claw's finger yaw."""


ROW_PITCH_M = (0.108, 0.118)
"""Bottom-row spacing range [m]: the mouths (~9.4 cm across) clear by 1.5-2.5 cm (a set-down is good to
~1 cm); an upper cup's lip (~4.4 cm from its axis) lands on both supports' tops (~3.2 cm radius) 5.4-5.9 cm
either side."""


ROW_TURN_RAD = (0.2, 0.45)
"""The bottom row's direction: world x turned this far outwards (towards the anchor hand's side) [rad]."""


CLAW_YAW_RAD = 1.1
"""The claw's fingers point this far round from forward towards the midline [rad]: across the table (pi/2)
the arm reaches neither end of the row well, fingers forward (the mugs' claw) fail to lift a cup off a nest."""
CLAW_YAW_SPREAD_RAD = 0.1
"""... give or take this much [rad]."""


def pyramid_plan(op: Operator, geo: CupGeometry) -> PyramidPlan:
    rng = op.rng
    stacks = sorted(nests(op, geo), key=lambda g: cup_xyz(op, g[0])[1])  # right (-y) first
    if len(stacks) != 2 or any(len(g) != 3 for g in stacks):
        raise ValueError(f"the pyramid script needs two nests of three cups, found {stacks}")
    k = int(rng.integers(2))
    anchor, other = stacks[k], stacks[1 - k]
    anchor_hand = ("right", "left")[k]
    base = cup_xyz(op, anchor[0])
    pitch = float(rng.uniform(*ROW_PITCH_M))
    # The row turns outwards at the front (about the anchor arm's reach circle): the front end stays within
    # reach, the back end clear of the other nest.
    out = 1.0 if anchor_hand == "left" else -1.0
    turn = float(rng.uniform(*ROW_TURN_RAD))
    u = np.array([np.cos(turn), out * np.sin(turn), 0.0])
    sign = 1.0 if rng.random() < 0.5 else -1.0  # which end first
    ends = tuple(base + s * pitch * u for s in (sign, -sign))
    middles = tuple(base + 0.5 * s * pitch * u + [0.0, 0.0, geo.level_m] for s in (sign, -sign))
    top = base + [0.0, 0.0, 2 * geo.level_m]
    # Fingers across the row from the hand's own side (the row turns by less than the claw's yaw spread).
    yaw = {
        "left": -CLAW_YAW_RAD + float(rng.uniform(-CLAW_YAW_SPREAD_RAD, CLAW_YAW_SPREAD_RAD)),
        "right": CLAW_YAW_RAD + float(rng.uniform(-CLAW_YAW_SPREAD_RAD, CLAW_YAW_SPREAD_RAD)),
    }
    return PyramidPlan(anchor, other, anchor_hand, ends, middles, top, yaw)


def carry_z(op: Operator, geo: CupGeometry, name: str, goal_z: float) -> float:
    """Height of the carried cup's top that keeps its mouth 2 cm above every other cup's top (but those in a
    hand) and its goal."""
    from spd_sim import hands_touching

    tops = [cup_xyz(op, n)[2] for n in cup_names(op) if n != name and not hands_touching(op.scene, n)]
    return max(max(tops), goal_z - geo.level_m) + geo.level_m + 0.02


def standing_at(op: Operator, name: str, goal: np.ndarray, tol_m: float = 0.02) -> bool:
    p = cup_xyz(op, name)
    return mouth_down(op, name) and bool(np.linalg.norm(p - goal) < tol_m)


def move_cup(
    op: Operator,
    side: str,
    geo: CupGeometry,
    name: str,
    goal: np.ndarray | Callable[[], np.ndarray],
    speed: float,
    yaw: float,
    ready: Callable[[], bool] = lambda: True,
    on_lifted: Callable[[], None] = lambda: None,
    wait_s: float = 30.0,
) -> Generator[None, None, bool]:
    """Take cup `name`, carry it over `goal` (or `goal()`, looked at once the cup is up) once `ready()` holds,
    and set it down there; whether it stands there after."""
    goal_now = goal if callable(goal) else (lambda: goal)
    lift = carry_z(op, geo, name, goal_now()[2])
    if not (yield from take_cup(op, side, geo, name, yaw, speed, lift)):
        return False
    on_lifted()
    yield from wait_until(op, ready, wait_s)
    if not ready():
        return False
    goal = goal_now()
    yield from place_cup(op, side, geo, name, goal, carry_z(op, geo, name, goal[2]), speed)
    return standing_at(op, name, goal)


SPEED_RANGE = (0.85, 1.0)
"""The operator's pace: every move's duration is scaled by a factor drawn from this range. Five cups moved
in the task's 45 s leave no time to spare: the top cup comes down at 40-44 s."""


def cups_pyramid(op: Operator) -> Iterator[None]:
    """Take both nests apart and build the pyramid (rubric `cup_stacking`, 8 points: 2 nests apart, 6 cups).

    The bottom cup of one nest (the anchor, chosen from the seed) stays where it is, as the middle of the
    bottom row, which runs along world x. The hand on its side takes the anchor nest's two upper cups one at
    a time in a top claw (palm down on the cup's top, thumb and fingers on opposite walls across the row,
    fingertip pads just touching the wall above the nested cup's top: the thin walls let a pressing fingertip
    through, and it then hooks the cup or grips the one nested inside) and sets them down at the row's ends.
    The other hand takes its nest apart from the top: its top cup onto the anchor cup and the first row end
    (once the anchor cup is clear and the anchor hand away), its middle cup onto the anchor cup and the
    second end, its bottom cup on top. Each set-down watches the carried cup (not the hand) to bring it over
    its spot, lowers it slowly until it rests (a hand that keeps going pushes the cup into the palm, where it
    jams), opens radially and rises. A failed lift is retried with other claws; a set-down that did not stand
    stops the stages that depend on it.
    """
    geo = cup_geometry(op)
    plan = pyramid_plan(op, geo)
    a, o = plan.anchor_hand, ("left" if plan.anchor_hand == "right" else "right")
    speed = float(op.rng.uniform(*SPEED_RANGE))
    anchor_cup = plan.anchor[0]
    ends = (plan.anchor[2], plan.anchor[1])
    middles = (plan.other[2], plan.other[1])
    state = {"first_up": False, "anchor_clear": False, "ends": [None, None], "middles": [None, None]}

    def on_level(name: str, level: int) -> bool:
        return mouth_down(op, name) and abs(cup_xyz(op, name)[2] - (level + 1) * geo.level_m) < 0.01

    def supports(i: int) -> bool:
        """The anchor cup and row end i stand on the table, far enough apart for a cup to bridge them."""
        gap = np.linalg.norm((cup_xyz(op, ends[i]) - cup_xyz(op, anchor_cup))[:2])
        return on_level(anchor_cup, 0) and on_level(ends[i], 0) and 0.085 < gap < 0.13

    def middle_goal(i: int) -> np.ndarray:
        return 0.5 * (cup_xyz(op, anchor_cup) + cup_xyz(op, ends[i])) + [0.0, 0.0, geo.level_m]

    def top_goal() -> np.ndarray:
        return 0.5 * (cup_xyz(op, middles[0]) + cup_xyz(op, middles[1])) + [0.0, 0.0, geo.level_m]

    def anchor_hand() -> Iterator[None]:
        for i in range(2):
            ok = yield from move_cup(
                op,
                a,
                geo,
                ends[i],
                plan.row_ends[i],
                speed,
                plan.yaw_rad[a],
                on_lifted=lambda i=i: state.update(
                    first_up=True, anchor_clear=state["anchor_clear"] or i == 1
                ),
            )
            state["ends"][i] = ok
            state["anchor_clear"] |= i == 1
        yield from go_home(op, a, speed)

    def ready(i: int) -> bool:
        return state["anchor_clear"] and supports(i) and not _hand_near(op, a, middle_goal(i), 0.18)

    def other_hand() -> Iterator[None]:
        # Start once the anchor hand has lifted its first cup: this hand's top cup is up as the anchor clears.
        yield from wait_until(op, lambda: state["first_up"] or state["ends"][0] is not None, 30.0)
        for i in range(2):
            yield from wait_until(op, lambda i=i: state["ends"][i] is not None, 30.0)
            if not supports(i) and state["ends"][i] is not None and state["anchor_clear"]:
                break
            ok = yield from move_cup(
                op,
                o,
                geo,
                middles[i],
                lambda i=i: middle_goal(i),
                speed,
                plan.yaw_rad[o],
                ready=lambda i=i: ready(i),
            )
            state["middles"][i] = ok and on_level(middles[i], 1)
            if not state["middles"][i]:
                break
        else:
            if on_level(middles[0], 1) and on_level(middles[1], 1):
                yield from move_cup(op, o, geo, plan.other[0], top_goal, speed, plan.yaw_rad[o])
        yield from go_home(op, o, speed)

    yield from together(anchor_hand(), other_hand())
    yield from op.wait(0.5)


def _hand_near(op: Operator, side: str, point: np.ndarray, dist_m: float) -> bool:
    """Whether `side`'s wrist is within `dist_m` of `point` horizontally (in the way of another set-down)."""
    return bool(np.linalg.norm(op.wrist_pose(side)[0][:2] - point[:2]) < dist_m)
