"""Bottles: pick a bottle and toss it into the bin.

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Generator, Iterator

import numpy as np

from spd_vr._scripted.operator import Operator, hand_shape, rot_axis


@dataclasses.dataclass(frozen=True)
class BottleGrasp:
    """Side power grasp of a standing bottle, in the wrist frame (x volar, z along the fingers) [m]."""

    knuckle_z_m: float = 0.082
    """Along the fingers, where the body's far side should lie: just short of the knuckles (~0.09)."""
    min_axis_z_m: float = 0.035
    """The bottle's axis no nearer the wrist than this (wide bottles would press on the thumb's base)."""
    thumb_closure: float = 0.7
    close_s: float = 1.0
    """Time to curl the fingers from open to the grip [s] (scaled by the operator's speed)."""
    palm_gap_m: float = 0.022
    """Bottle axis offset beyond its radius along the palm normal (the palm surface is ~2 cm volar)."""
    grasp_z_m: float = 0.08
    """Height of the grasp point on the bottle's axis (lower on short bodies)."""
    pitch_rad: float = 0.35
    """Fingers pitched down from horizontal in the palm plane: the arm cannot hold the hand level so low."""
    approach_m: float = 0.07
    """Side-on approach: start this far out from the grasp pose along the palm normal."""
    palm_centre_z_m: float = 0.05
    """Clamp: the palm's centre along the fingers from the wrist site."""
    below_top_m: float = 0.03
    """Clamp: palm centres this far below the top of the bottle's body."""
    clamp_tilt_rad: dict[str, float] = dataclasses.field(default_factory=lambda: {"left": 0.5, "right": 1.2})
    """Clamp: fingers this far below horizontal per hand; different, so the wrist housings above the palms
    do not meet (with equal tilts they collide before the palms reach the bottle)."""
    carry_untilt_rad: float = 0.75
    """Clamp: both hands' fingers come up this much together while lifting."""
    clamp_curl: float = 0.5
    """Clamp: finger closure (0 flat, 1 fist), enough for the fingertips to clear the table."""
    squeeze_m: float = 0.015
    """The palm's target this far inside the bottle's surface (it stays in contact while the fingers curl)."""
    bin_short_m: float = 0.03
    """Carry the bottle's axis to this far short of the bin's centre (x), where the arms still reach."""
    swap_tilt_y_m: float = 0.0
    """Clamp: for a bottle left of this (y) the two hands' tilts swap."""
    max_attempts: int = 5
    """Bottles tried in turn while the clamp fails to lift one."""
    lifted_frac: float = 0.5
    """An attempt lifted the bottle when its underside is this fraction of the lift height up after it."""
    travel_clear_m: float = 0.12
    """Clamp: palm centres travel this far above the tallest bottle's top (the fingers hang below them)."""


def _bottle_params(op: Operator, i: int) -> tuple[float, float]:
    """(radius, body height) [m] of bottle i, from the task sample (what the operator sees)."""
    v = op.scene.sample.values
    return float(v[f"bottle_{i}/radius_m"]), float(v[f"bottle_{i}/body_height_m"])


def bottles_height_m(op: Operator, i: int) -> float:
    """Underside to cap top [m] of bottle i, from the task sample."""
    v = op.scene.sample.values
    r, h = _bottle_params(op, i)
    shape = v[f"bottle_{i}/shape"]
    shoulder = 0.0 if shape == "slim" else r * (0.6 if shape != "square" else 0.3)
    return h + shoulder + float(v[f"bottle_{i}/neck_height_m"]) + 0.012


def side_grasp_rotation(side: str, pitch_rad: float = 0.0) -> np.ndarray:
    """Wrist orientation of the side grasp: fingers forward (+x), palm facing the robot's midline, thumb up.

    Right hand: volar +y, wrist y (towards the thumb) up. Left hand (mirror image, thumb at wrist -y): volar
    -y, wrist y down.
    """
    if side == "right":
        x, y = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    else:
        x, y = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0])
    z = np.cross(x, y)
    R = np.stack([x, y, z], axis=1)
    return rot_axis(x, -pitch_rad if side == "left" else pitch_rad) @ R


def hand_footprints_xy(p_xy_m: np.ndarray, radius_m: float, approach_m: float) -> dict[str, np.ndarray]:
    """Per hand, the table area (x0, x1, y0, y1) [m] it sweeps clamping a bottle at `p_xy_m`: coming straight
    down at the approach pose beside the body, palm (~9 cm wide) at the bottle's x, fingers reaching forward
    (+x). A neighbour beside the bottle or diagonally in front of it is in the way; one behind is not."""
    x, y = p_xy_m
    near, far = radius_m + 0.005, radius_m + 0.04 + approach_m
    return {
        "left": np.array([x - 0.045, x + 0.15, y + near, y + far]),
        "right": np.array([x - 0.045, x + 0.15, y - far, y - near]),
    }


def standing(op: Operator, name: str) -> bool:
    """Whether bottle `name` stands upright on the table (not knocked over, not fallen off)."""
    p, R = op.body_pose(name)
    return bool(R[2, 2] > 0.95 and abs(p[2]) < 0.01)


def choose_bottle(
    op: Operator,
    approach_m: float = 0.07,
    exclude: tuple[str, ...] = (),
    near_xy_m: np.ndarray | None = None,
) -> str | None:
    """The bottle both hands can get at: fewest neighbours in the hands' way, then nearest the midline (or,
    given `near_xy_m`, nearest that world point).

    Only standing bottles not in `exclude` (already tried) are candidates; None when there is none.
    """
    v = op.scene.sample.values
    names = [o.body for o in op.scene.objects if o.body.startswith("bottle_")]
    pos = np.array([op.body_pose(n)[0][:2] for n in names])
    radii = np.array([float(v[f"{n}/radius_m"]) for n in names])
    cost = []
    for k in range(len(names)):
        if names[k] in exclude or not standing(op, names[k]):
            cost.append(np.inf)
            continue
        blocked = 0
        for box in hand_footprints_xy(pos[k], radii[k], approach_m).values():
            for j in range(len(names)):
                if j == k:
                    continue
                nearest = np.clip(pos[j], box[[0, 2]], box[[1, 3]])
                blocked += bool(np.linalg.norm(pos[j] - nearest) < radii[j] + 0.005)
        near = abs(pos[k, 1]) if near_xy_m is None else float(np.linalg.norm(pos[k] - near_xy_m))
        cost.append(blocked + near + 0.3 * max(0.0, pos[k, 0] - 0.4))
    k = int(np.argmin(cost))
    return names[k] if np.isfinite(cost[k]) else None


def clamp_rotation(side: str, fingers_down_rad: float) -> np.ndarray:
    """Wrist orientation of the two-palm clamp: palm facing the robot's midline, fingers forward and tilted
    `fingers_down_rad` below horizontal (pi/2: straight down, thumb forward)."""
    return side_grasp_rotation(side, fingers_down_rad)


def bottles_toss(op: Operator, grasp: BottleGrasp = BottleGrasp()) -> Iterator[None]:
    """Clamp a bottle's body between both palms from above, lift it over the bin and let go.

    Both hands come down beside the bottle, palms facing it, fingers pointing down and curled a little (they
    must clear the table), thumbs forward; they close in until both palms press on the body's upper part,
    lift it above the bin's rim together, carry it over the bin and open outwards. When the bottle stays on
    the table (it slipped out of the clamp), the operator lets go, raises the hands and tries the next bottle.
    """
    speed = float(op.rng.uniform(0.9, 1.2))
    tried: tuple[str, ...] = ()
    for _ in range(grasp.max_attempts):
        # Untried bottles first; once none stands, the still standing ones again (not the last one tried).
        name = choose_bottle(op, exclude=tried) or choose_bottle(op, exclude=tried[-1:])
        if name is None:
            return
        lifted = yield from clamp_and_toss(op, grasp, name, speed)
        if lifted:
            return
        tried += (name,)


@dataclasses.dataclass(frozen=True)
class ClampHold:
    """A two-palm clamp on a bottle as `clamp_bottle` leaves it (palms pressed on the body, not lifted)."""

    name: str
    tilt_rad: dict[str, float]
    """Per hand, the fingers' tilt below horizontal [rad]."""
    normal: dict[str, np.ndarray]
    """Per hand, the palm normal (3,) in the world (towards the bottle)."""
    axis_m: np.ndarray
    """(3,) world point on the bottle's axis at the palms' height, where the clamp closed."""
    z_travel_m: float
    """Height [m] the palm centres travel at above the bottles."""


def clamp_bottle(
    op: Operator, grasp: BottleGrasp, name: str, speed: float
) -> Generator[None, None, ClampHold]:
    """Both hands come down beside bottle `name` (palms facing it, fingers tilted down and curled a little,
    thumbs forward) and close in until both palms press on the body's upper part; returns the hold."""
    i = int(name.split("_")[1])
    radius, height = _bottle_params(op, i)
    p_bottle = op.body_pose(name)[0]
    sides = ("left", "right")
    normal = {"left": np.array([0.0, -1.0, 0.0]), "right": np.array([0.0, 1.0, 0.0])}  # palm normals
    # The hand reaching across the midline tilts its fingers down less (it reaches less far forward).
    tilt = dict(grasp.clamp_tilt_rad)
    if p_bottle[1] > grasp.swap_tilt_y_m:
        tilt = {"left": tilt["right"], "right": tilt["left"]}
    R = {s: clamp_rotation(s, tilt[s]) for s in sides}
    cup = {s: hand_shape(s, rest=grasp.clamp_curl, thumb=0.3) for s in sides}
    yield from op.move_both({s: (None, None, cup[s]) for s in sides}, 0.4 * speed)
    for s in sides:
        op.set_point(s, np.array([radius + grasp.palm_gap_m, 0.0, grasp.palm_centre_z_m]))
        op.servo[s] = True
    z = height - grasp.below_top_m
    axis = np.array([*p_bottle[:2], z])
    out = {s: axis - grasp.approach_m * normal[s] for s in sides}
    # Travel above every bottle (the tilted fingers reach ~0.1 m below the palm), then come straight down.
    tops = [
        bottles_height_m(op, int(o.body.split("_")[1]))
        for o in op.scene.objects
        if o.body.startswith("bottle_")
    ]
    z_travel = max(max(tops) + grasp.travel_clear_m, out["left"][2] + 0.1)
    yield from op.move_both({s: ([*out[s][:2], z_travel], R[s], None) for s in sides}, 1.4 * speed)
    yield from op.move_both({s: (out[s], None, None) for s in sides}, 1.0 * speed)
    for s in sides:
        op.servo[s] = False
    yield from op.move_both({s: (axis + grasp.squeeze_m * normal[s], None, None) for s in sides}, 0.8 * speed)
    yield from op.wait(0.3)
    return ClampHold(name, tilt, normal, axis, z_travel)


def let_go_above(op: Operator, hold: ClampHold, speed: float) -> Iterator[None]:
    """Open the clamp outwards (palms back off, fingers open) and raise both hands to the travel height."""
    sides = ("left", "right")
    opened = {s: hand_shape(s, rest=0.1) for s in sides}
    yield from op.move_both(
        {s: (op.target[s].p_world_m - 0.04 * hold.normal[s], None, opened[s]) for s in sides}, 0.5 * speed
    )
    up = {s: np.array([*op.target[s].p_world_m[:2], hold.z_travel_m]) for s in sides}
    yield from op.move_both({s: (up[s], None, None) for s in sides}, 0.8 * speed)


def clamp_and_toss(op: Operator, grasp: BottleGrasp, name: str, speed: float) -> Generator[None, None, bool]:
    """One attempt of `bottles_toss` on bottle `name`; returns whether the clamp lifted it (then it was
    carried over the bin and let go) or not (then the hands are open, above the bottles)."""
    from spd_sim.assets import bottles

    v = op.scene.sample.values
    sides = ("left", "right")
    hold = yield from clamp_bottle(op, grasp, name, speed)
    tilt, normal, axis = hold.tilt_rad, hold.normal, hold.axis_m
    bin_p, _ = op.body_pose(bottles.BIN_NAME)
    rim = float(v["bin/wall_height_m"])
    lift = rim + 0.06  # the bottle's underside clears the rim
    hold_p = {s: op.target[s].p_world_m.copy() for s in sides}
    # Lift, and turn the clamp as one about the palms' common normal: the fingers come up towards level,
    # where the arms reach further forward (the bottle tilts with the hands, its top towards the robot).
    R_carry = {s: clamp_rotation(s, tilt[s] - grasp.carry_untilt_rad) for s in sides}
    yield from op.move_both({s: (hold_p[s] + [0.0, 0.0, lift], R_carry[s], None) for s in sides}, 1.2 * speed)
    if op.body_pose(name)[0][2] < grasp.lifted_frac * lift:  # it slipped out: let go, hands up and clear
        yield from let_go_above(op, hold, speed)
        return False
    over = np.array([bin_p[0] - grasp.bin_short_m - axis[0], bin_p[1] - axis[1], lift])
    for s in sides:
        op.correction[s] = np.zeros(3)
        op.servo[s] = True  # watch the hands: the arms sag far out
    yield from op.move_both({s: (hold_p[s] + over, None, None) for s in sides}, 1.6 * speed)
    yield from op.wait(0.4)
    yield from op.move_both(
        {s: (op.target[s].p_world_m - 0.05 * normal[s], None, None) for s in sides}, 0.5 * speed
    )
    yield from op.wait(0.6)
    yield from op.move_both(
        {s: (op.target[s].p_world_m + np.array([-0.05, 0.0, 0.08]), None, None) for s in sides}, 0.8 * speed
    )
    yield from op.wait(0.4)
    return True
