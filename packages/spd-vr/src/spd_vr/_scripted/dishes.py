"""Dishes: lift the plates off the table and stand them in the rack (`rack_dishes`), and take them out of
the rack and lay them flat in front of the hands (`plate_dishes`).

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.

A plate lies flat (4-6 mm thick, rim edge 4-17 mm above the table) and weighs 0.2-0.6 kg: no fingertip gets
under it from above, a fingertip pressing its rim does not tip it (it needs 1.2-2.3x the plate's weight at the
very edge), and a squeeze of the rim edges between both hands' fingertips slides up over the rim. What works
is the hook of `hook_lift`: one hand's curled fingers come in at the table under the plate's outer rim edge
while the other hand's index fingertip holds the opposite rim down as a stop, and the hook raises its edge
on an arc about that stop, so the plate stands up on its far edge (the arc stops just short of upright).
`hand_over_to_rack` then makes the second grasp: the stop braces the plate's face, the hook pushes it just
past upright onto the brace and comes back over the top edge as a claw (`EdgeClaw`), which carries the
plate over a rack slot and lowers it between the pins (`set_in_slot`).

A plate standing in the rack is easy to hold: `plate_dishes` takes its top edge in a claw (`EdgeClaw`: palm
above the edge, index to pinky down the far face, thumb on the near face), lifts it out over the pins,
carries it to the hand's side of the table, lowers its bottom edge to just above the table and opens; the
plate falls flat.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Generator, Iterator

import numpy as np

from spd_vr._scripted.cups import TIP_PAD_M
from spd_vr._scripted.mugs import tips_shape
from spd_vr._scripted.operator import Operator, hand_shape, rot_axis


@dataclasses.dataclass(frozen=True)
class PlateView:
    """What the operator knows about a plate: body name, sizes [m] and rim angle [rad] (from the task sample)."""

    body: str
    radius_m: float
    well_radius_m: float
    thickness_m: float
    rim_angle_rad: float

    @property
    def rim_rise_m(self) -> float:
        """Height of the rim's outer edge above the well's top face [m]."""
        return (self.radius_m - self.well_radius_m) * float(np.tan(self.rim_angle_rad))

    def rim_top_z_m(self, radial_m: float) -> float:
        """Height of the rim's top face [m] at `radial_m` from the centre, plate lying flat."""
        return self.thickness_m + max(0.0, radial_m - self.well_radius_m) * float(np.tan(self.rim_angle_rad))


def plate_view(op: Operator, body: str) -> PlateView:
    v = op.scene.sample.values
    r = float(v[f"{body}/radius_m"])
    return PlateView(
        body,
        r,
        r * float(v[f"{body}/well_fraction"]),
        float(v[f"{body}/thickness_m"]),
        float(v[f"{body}/rim_angle_rad"]),
    )


def fingers_down_frame(inward_xy: np.ndarray, tilt_rad: float = 0.0) -> np.ndarray:
    """Wrist orientation: fingers pointing down, palm facing `inward_xy` (horizontal); with `tilt_rad` the
    fingertips swing out away from it (the palm turns down towards the plate, the curled fingers scoop in)."""
    x = np.array([inward_xy[0], inward_xy[1], 0.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, -1.0])
    R = np.stack([x, np.cross(z, x), z], axis=1)
    return rot_axis(R[:, 1], -tilt_rad) @ R


def palm_down_frame(yaw_rad: float, pitch_rad: float = 0.0) -> np.ndarray:
    """Wrist orientation: palm down (wrist x = world -z), fingers at world yaw `yaw_rad`, pitched `pitch_rad`
    down."""
    x = np.array([0.0, 0.0, -1.0])
    z = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    R = np.stack([x, np.cross(z, x), z], axis=1)
    return rot_axis(R[:, 1], pitch_rad) @ R


HOOK_TIPS_M = np.array(
    [
        [0.05, 0.01, 0.105],  # thumb, beside the index (y mirrored per side)
        [0.045, 0.025, 0.15],
        [0.045, 0.0, 0.15],
        [0.045, -0.022, 0.15],
        [0.045, -0.043, 0.15],
    ]
)
"""Fingertips (thumb..pinky) of the hook in the right hand's wrist frame [m]: fingers curled volar."""


def hook_tips(side: str, open_m: float = 0.0, thumb_up_m: float = 0.0) -> np.ndarray:
    """(5, 3) hook fingertips in `side`'s wrist frame; fingers `open_m` less curled, thumb `thumb_up_m` back."""
    t = HOOK_TIPS_M.copy()
    t[:, 1] *= 1.0 if side == "right" else -1.0
    t[1:, 0] -= open_m
    t[0, 2] -= thumb_up_m
    return t


@dataclasses.dataclass(frozen=True)
class HookTry:
    """One hook lift, drawn per attempt from the operator's seed."""

    hook_in_m: float
    """How far inside the rim edge the hook's fingertips go, at the table."""
    hook_z_m: float
    """Height of the hook's target point (between the index and middle fingertips) as it comes in under the
    rim: about the rim's rise, 7-14 mm."""
    stop_in_m: float
    """The stop's index fingertip this far inside the opposite rim edge."""
    arc_rad: float
    """The hook's arc about the stop (pi/2: the edge straight above the stop)."""
    arc_s: float
    """Duration of the arc [s]."""
    scoop: float
    """The hook turns against the plate by this fraction of the arc: its fingertips swing in under it."""
    upright_rad: float = np.pi
    """The arc stops once the plate stands this steep (its normal this far from vertical) [rad]: a plate
    carried on past upright falls onto the stop hand, where no claw reaches its top edge."""


UPRIGHT_DEG = (70.0, 80.0)
"""`HookTry.upright_rad` range [deg]: the hook stops the plate just short of upright, leaning into it."""
LIFTED_M = 0.05
"""The plate's centre of mass rose this far: lifted (the rubric's `LIFT_HEIGHT_M`)."""
MAX_ATTEMPTS = 4
RIM_TIE_M = 0.002
"""Rim heights [m] within about this of each other count as equal when choosing the first plate."""


def com_z_m(op: Operator, body: str) -> float:
    import mujoco

    i = mujoco.mj_name2id(op.scene.model, mujoco.mjtObj.mjOBJ_BODY, body)
    return float(op.scene.data.xipos[i, 2])


def rack_dishes(op: Operator) -> Iterator[None]:
    """Lift each plate in turn with `hook_lift` (rubric: "lifted", one point per plate), retrying a plate that
    stayed down with a fresh hook, and stand each lifted plate in a free slot on the hook hand's half of the
    rack (`hand_over_to_rack`; rubric: "racked", a point per plate while it stands there, released). Which
    plate goes first, every hook's depth, height, arc, stopping angle and speed, and every hand-over's slot,
    brace, lean, looks and carry time come from the seed; the hook is the plate's own-side hand (the other
    one cannot reach across), the stop is the other hand. In the task's 60 s the first plate is racked by
    ~30-45 s; the second is lifted and its hand-over rarely finishes."""
    rng = op.rng
    speed = float(rng.uniform(0.9, 1.15))
    plates = [o.body for o in op.scene.objects if o.free and o.body.startswith("plate_")]
    # The plate with the higher rim first (the hook gets under it more surely); near-equal rims: either.
    rise = {p: plate_view(op, p).rim_rise_m for p in plates}
    order = sorted(rng.permutation(plates), key=lambda p: -round(rise[p] / RIM_TIE_M))
    z0 = {p: com_z_m(op, p) for p in plates}
    queue = list(order)  # a plate that stayed down goes to the back of the queue
    rack = rack_view(op)
    for _ in range(MAX_ATTEMPTS):
        if not queue:
            break
        body = queue.pop(0)
        plate = plate_view(op, body)
        hook = HookTry(
            hook_in_m=float(rng.uniform(0.015, 0.03)),
            hook_z_m=float(np.clip(plate.rim_rise_m + rng.uniform(-0.002, 0.003), 0.007, 0.014)),
            stop_in_m=float(rng.uniform(0.008, 0.014)),
            arc_rad=float(np.radians(rng.uniform(105.0, 115.0))),
            arc_s=float(rng.uniform(5.0, 6.0)),
            scoop=float(rng.uniform(0.35, 0.7)),
            upright_rad=float(np.radians(rng.uniform(*UPRIGHT_DEG))),
        )
        c, _ = op.body_pose(body)
        hooker = "left" if c[1] > 0 else "right"
        stopper = "right" if hooker == "left" else "left"
        up = yield from hook_lift(op, plate, hook, speed, z0[body])
        if up:
            yield from hand_over_to_rack(op, plate, hooker, stopper, rack, rack_try(op, rack, hooker), speed)
        yield from let_go(op, speed)
        if not up:
            queue.append(body)


def hook_lift(
    op: Operator, plate: PlateView, hook: HookTry, speed: float, z0_m: float
) -> Generator[None, None, bool]:
    """Tip `plate` up on its far edge: the stop's index fingertip holds the rim nearest the midline down, the
    hook's curled fingers come in at the table under the outer rim and raise it on an arc about the stop.
    Returns whether the plate's centre of mass rose `LIFTED_M` above `z0_m` (the operator sees it stand up)."""
    c, _ = op.body_pose(plate.body)
    hooker = "left" if c[1] > 0 else "right"
    stopper = "right" if hooker == "left" else "left"
    out = np.array([0.0, np.sign(c[1]) or 1.0, 0.0])  # from the plate's centre to the hooked edge
    point = hand_shape(stopper, rest=1.0, index=0.0, thumb=0.9)
    yield from op.move(stopper, 0.5 * speed, shape=point)
    op.set_point(stopper, op.point_offset(stopper, op.fingertip(stopper, "index")))
    op.servo[stopper] = True
    # (A stop fingertip on the table outside the rim instead held the plate less well: 1 lift in 6 seeds
    # against 3 in 6, first attempts.)
    p_stop = c - out * (plate.radius_m - hook.stop_in_m)
    z_stop = plate.rim_top_z_m(plate.radius_m - hook.stop_in_m) - 0.015  # pressing into the rim
    R_stop = palm_down_frame(float(np.arctan2(out[1], out[0])), pitch_rad=0.7)
    R_hook = fingers_down_frame(-out, tilt_rad=0.3)
    edge = c + out * plate.radius_m
    tips_open = hook_tips(hooker, open_m=0.03, thumb_up_m=0.04)
    yield from op.move(hooker, 0.5 * speed, shape=tips_shape(hooker, tips_open))
    op.set_point(hooker, np.mean(tips_open[1:3], axis=0))
    op.servo[hooker] = True
    yield from op.move_both(
        {
            stopper: (p_stop + [0.0, 0.0, 0.05], R_stop, None),
            hooker: (edge + out * 0.02 + [0.0, 0.0, 0.10], R_hook, None),
        },
        1.5 * speed,
    )
    yield from op.move(stopper, 0.8 * speed, p_world_m=np.r_[p_stop[:2], z_stop])
    yield from op.wait(0.5)
    yield from op.move(hooker, 1.0 * speed, p_world_m=edge + out * 0.02 + [0.0, 0.0, hook.hook_z_m])
    yield from op.move(hooker, 0.8 * speed, p_world_m=edge - out * hook.hook_in_m + [0.0, 0.0, hook.hook_z_m])
    yield from op.move(hooker, 0.6 * speed, shape=tips_shape(hooker, hook_tips(hooker)))
    yield from op.wait(0.3)
    # The hooked edge goes round the stop (the plate stands up on its far edge) while the fingertips swing in
    # under the plate (`scoop`): turning the hand with the plate lets the rim slip off the fingertips, and a
    # hand that keeps its orientation loses big plates at ~33 degrees (held-out seeds 21-23).
    pivot = c - out * plate.radius_m + [0.0, 0.0, 0.005]
    axis = np.cross(out, [0.0, 0.0, 1.0])
    p0 = op.target[hooker].p_world_m.copy()
    n = 10
    R0 = op.target[hooker].R_world.copy()
    for k in range(1, n + 1):
        phi = hook.arc_rad * k / n
        goal = pivot + rot_axis(axis, phi) @ (p0 - pivot)
        R = rot_axis(axis, -hook.scoop * phi) @ R0
        for _ in op.move(hooker, hook.arc_s / n * speed, p_world_m=goal, R_world=R):
            if tilt_rad(op, plate.body) > hook.upright_rad:
                break
            yield
        else:
            continue
        # Steep enough: the hook holds still where it is (its servo, pushing on, tips the plate over).
        op.servo[hooker] = False
        op.correction[hooker] = np.zeros(3)
        op.set_point(hooker, op.target[hooker].point_in_wrist_m)
        op.target[hooker].R_world = op.wrist_pose(hooker)[1]
        break
    yield from op.wait(0.5)
    return com_z_m(op, plate.body) > z0_m + LIFTED_M


def tilt_rad(op: Operator, body: str) -> float:
    """The angle between the plate's normal and world up [rad]: 0 lying flat, pi/2 standing on its edge."""
    return float(np.arccos(np.clip(op.body_pose(body)[1][2, 2], -1.0, 1.0)))


def let_go(op: Operator, speed: float) -> Iterator[None]:
    """Open both hands, raise them and bring them back to their home poses."""
    for s in op.target:
        op.servo[s] = False
        op.correction[s] = np.zeros(3)
    opened = {s: hand_shape(s, rest=0.0, thumb=0.2) for s in op.target}
    yield from op.move_both({s: (None, None, opened[s]) for s in op.target}, 0.5 * speed)
    yield from op.move_both(
        {s: (op.target[s].p_world_m + [0.0, 0.0, 0.08], None, None) for s in op.target}, 0.8 * speed
    )
    for s in op.target:
        op.set_point(s, np.zeros(3))
    home = op.home
    yield from op.move_both(
        {s: (home[s].p_world_m, home[s].R_world, home[s].shape) for s in op.target}, 1.2 * speed
    )
    yield from op.wait(0.3)


def plate_depth_m(plate: PlateView) -> float:
    """Overall depth of the plate along its normal [m] (underside to the rim's top edge)."""
    return plate.thickness_m + plate.rim_rise_m + plate.thickness_m * float(np.cos(plate.rim_angle_rad)) / 2


@dataclasses.dataclass(frozen=True)
class EdgeClaw:
    """A claw on a standing plate's top edge: the palm above it, the fingers over it down the far face, the
    thumb on the near face, both `depth_m` below the edge (world coordinates)."""

    side: str
    top_m: np.ndarray
    """(3,) the plate's top edge, on its mid-plane."""
    fingers_dir: np.ndarray
    """(3,) horizontal unit vector from the near face to the far face (the fingers point along it)."""
    radius_m: float
    half_depth_m: float
    finger_depth_m: float = 0.035
    thumb_depth_m: float = 0.03
    thumb_lateral_m: float = 0.02
    """The thumb's fingertip this far along the hand's lateral axis (right hand: towards the index) [m]."""

    @property
    def lateral_dir(self) -> np.ndarray:
        return np.cross(np.array([0.0, 0.0, 1.0]), self.fingers_dir)

    def wrist(self) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,), orientation (3, 3)) of the wrist: palm down, knuckles just above the edge."""
        f = self.fingers_dir
        R = palm_down_frame(float(np.arctan2(f[1], f[0])))
        knuckle_in_wrist = np.array([0.02, 0.0, 0.09])
        knuckle_world = self.top_m + np.array([0.0, 0.0, 0.012]) - f * (0.105 - 0.09)
        return knuckle_world - R @ knuckle_in_wrist, R

    def shape(self, squeeze_m: float, open_m: float = 0.0) -> np.ndarray:
        """Keypoints with the fingertips `squeeze_m` inside the faces (or `open_m` outside them)."""
        p_wrist, R = self.wrist()
        mirror = 1.0 if self.side == "right" else -1.0
        gap = self.half_depth_m + open_m - squeeze_m
        down = np.array([0.0, 0.0, -1.0])
        tips = np.zeros((5, 3))
        ty = self.thumb_lateral_m * mirror
        tips[0] = self.top_m - self.fingers_dir * gap + down * self.thumb_depth_m
        for k, y in enumerate(FINGER_Y_M):
            y = mirror * y
            sag = self.radius_m - np.sqrt(max(self.radius_m**2 - y**2, 1e-6))  # the edge drops sideways
            tips[1 + k] = (
                self.top_m
                + self.fingers_dir * gap
                + down * (self.finger_depth_m + sag)
                + self.lateral_dir * y
            )
        tips[0] = tips[0] + self.lateral_dir * ty
        return tips_shape(self.side, (tips - p_wrist) @ R)


FINGER_Y_M = (0.025, 0.0, -0.022, -0.043)
"""Lateral position (wrist frame y, right hand) of the index..pinky fingertips."""


def edge_claw(op: Operator, plate: PlateView, side: str) -> EdgeClaw:
    """The claw of `side` on `plate` standing in the rack, its fingers towards the robot's midline side."""
    p, R = op.body_pose(plate.body)
    normal = R[:, 2]
    depth = plate_depth_m(plate)
    # The highest point of the mid-plane's circle (the plate may lean against the pins).
    up = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
    top = p + normal * (depth / 2) + plate.radius_m * up / np.linalg.norm(up)
    n = np.array([normal[0], normal[1], 0.0])
    n /= np.linalg.norm(n)
    towards_mid = np.array([0.0, -1.0 if side == "left" else 1.0, 0.0])
    f = n if float(np.dot(n, towards_mid)) > 0 else -n
    return EdgeClaw(side, top, f, plate.radius_m, depth / 2)


def plate_dishes(op: Operator) -> Iterator[None]:
    """Take each plate out of the rack in a claw on its top edge (`EdgeClaw`) and lay it flat in front of the
    hand: the plate further left goes to the left hand, the other to the right; the order of the plates and
    the speed come from the seed."""
    rng = op.rng
    speed = float(rng.uniform(0.9, 1.15))
    plates = [o.body for o in op.scene.objects if o.free and o.body.startswith("plate_")]
    ys = {b: op.body_pose(b)[0][1] for b in plates}
    order = list(rng.permutation(plates))
    for body in order:
        others = [b for b in plates if b != body]
        side = "left" if all(ys[body] >= ys[o] for o in others) else "right"
        yield from take_out_and_lay(op, plate_view(op, body), side, speed)


def take_out_and_lay(op: Operator, plate: PlateView, side: str, speed: float) -> Iterator[None]:
    claw = edge_claw(op, plate, side)
    p_wrist, R = claw.wrist()
    op.set_point(side, np.zeros(3))
    op.servo[side] = True
    yield from op.move(
        side, 1.6 * speed, p_world_m=p_wrist + [0.0, 0.0, 0.06], R_world=R, shape=claw.shape(0.0, 0.03)
    )
    yield from op.move(side, 0.8 * speed, p_world_m=p_wrist)
    yield from op.wait(0.4)
    yield from op.move(side, 0.6 * speed, shape=claw.shape(0.012))
    yield from op.wait(0.3)
    yield from op.move(side, 1.2 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.12])
    out = 1.0 if side == "left" else -1.0
    spot = np.array([0.30, 0.19 * out, 0.0])
    p_plate, _ = op.body_pose(plate.body)
    carry = op.target[side].p_world_m + (spot - p_plate) * [1.0, 1.0, 0.0]
    yield from op.move(side, 1.8 * speed, p_world_m=carry)
    p_plate, _ = op.body_pose(plate.body)
    bottom_z = p_plate[2] - plate.radius_m
    yield from op.move(side, 1.0 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.012 - bottom_z])
    yield from op.move(side, 0.5 * speed, shape=claw.shape(0.0, 0.03))
    yield from op.move(side, 0.8 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.08])
    op.servo[side] = False
    home = op.home[side]
    yield from op.move(side, 1.2 * speed, p_world_m=home.p_world_m, R_world=home.R_world, shape=home.shape)


@dataclasses.dataclass(frozen=True)
class RackView:
    """What the operator sees of the dish rack (static): its frame and slots, read off the model's pins."""

    p_world_m: np.ndarray
    """(3,) the rack frame's origin (centre of its base on the table)."""
    R_world: np.ndarray
    """(3, 3) the rack frame (slots along its y axis, pin rows at +-x)."""
    slot_y_m: tuple[float, ...]
    """Centre of each slot along the rack's y (midway between two pins of a row)."""
    floor_top_m: float
    """Height of the floor a racked plate stands on, world z."""
    pin_top_m: float
    """Height of the pins' tops, world z."""

    def slot_world_m(self, slot: int) -> np.ndarray:
        """(3,) world position of `slot`'s centre on the floor."""
        return (
            self.p_world_m
            + self.R_world @ np.array([0.0, self.slot_y_m[slot], 0.0])
            + [
                0.0,
                0.0,
                self.floor_top_m - self.p_world_m[2],
            ]
        )


def rack_view(op: Operator) -> RackView:
    m = op.scene.model
    rack = next(o.body for o in op.scene.objects if o.kind == "dish_rack")
    p, R = op.body_pose(rack)
    pins = sorted(
        (m.geom(i) for i in range(m.ngeom) if m.geom(i).name.startswith(f"{rack}_pin_0_")),
        key=lambda g: float(g.pos[1]),
    )
    ys = [float(g.pos[1]) for g in pins]
    floor = m.geom(f"{rack}_floor")
    return RackView(
        p,
        R,
        tuple(0.5 * (a + b) for a, b in itertools.pairwise(ys)),
        float(p[2] + floor.pos[2] + floor.size[2]),
        float(p[2] + pins[0].pos[2] + pins[0].size[1] + pins[0].size[0]),
    )


def plate_mid_m(op: Operator, plate: PlateView) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, normal, up) of `plate` now: the centre of its mid-plane [m], its normal, and the in-plane
    unit vector closest to world up (for a standing plate: from its bottom point to its top)."""
    p, R = op.body_pose(plate.body)
    normal = R[:, 2]
    up = np.array([0.0, 0.0, 1.0]) - normal[2] * normal
    return p + normal * (plate_depth_m(plate) / 2), normal, up / max(np.linalg.norm(up), 1e-9)


@dataclasses.dataclass(frozen=True)
class RackTry:
    """One hand-over into the rack after a hook lift, drawn per attempt from the operator's seed."""

    slot: int
    brace_up_m: float
    """The stop's fingertip braces the plate's face this far above its centre (the plate stood upright)."""
    lean_rad: float
    """The hook pushes the plate this far past upright, onto the brace (placed for that lean)."""
    settle_looks: int
    """How many more times the carrying hand looks at the plate just above the pins and corrects."""
    drop_m: float
    """The claw opens with the plate's bottom this far above the rack floor."""
    carry_s: float


def hand_over_to_rack(
    op: Operator, plate: PlateView, hooker: str, stopper: str, rack: RackView, go: RackTry, speed: float
) -> Iterator[None]:
    """From the end of a hook lift (the plate standing on its edge, leaning into the hook over its top edge;
    the stop's fingertip low on its top face, which faces the stop), stand it in rack slot `go.slot`.

    The stop's fingertip backs off clear of the rim, comes up and braces the face at about the centre of an
    upright plate; the hook pushes the plate just past upright onto it, lets go and comes back over the top
    edge as a claw (`EdgeClaw`: fingers down the braced face, thumb facing them on the other); the brace
    withdraws; the claw sets the plate in the slot (`set_in_slot`)."""
    # Both hands ease off: their targets go to where they are (the hook's servo pushed on against the plate
    # and the stop; let go of the stop, it would push the plate over).
    for s in (hooker, stopper):
        op.servo[s] = False
        op.correction[s] = np.zeros(3)
        op.set_point(s, op.target[s].point_in_wrist_m)
        op.target[s].R_world = op.wrist_pose(s)[1]
    yield from op.wait(0.3)
    c, normal, up = plate_mid_m(op, plate)
    towards_stop = np.array([0.0, -1.0 if hooker == "left" else 1.0, 0.0])
    n_stop = normal if float(np.dot(normal, towards_stop)) > 0 else -normal  # the braced face, outwards
    n_flat = np.array([n_stop[0], n_stop[1], 0.0]) / max(float(np.linalg.norm(n_stop[:2])), 1e-9)
    # The brace: where the face's well is once the plate stands upright on its bottom point now.
    bottom = c - up * plate.radius_m
    c_upright = bottom + [0.0, 0.0, plate.radius_m]
    well = c_upright + n_flat * (plate.thickness_m - plate_depth_m(plate) / 2 if n_stop @ normal > 0 else 0.0)
    # ... leaning `go.lean_rad` onto it: a plate just past upright still rocks back on the width of its rim.
    lean_out = (plate.radius_m + go.brace_up_m) * float(np.tan(go.lean_rad))
    brace = well + [0.0, 0.0, go.brace_up_m] + n_flat * (TIP_PAD_M + lean_out)  # the fingertip's pad there
    clear = n_flat * (plate.rim_rise_m + plate_depth_m(plate) + 0.03)
    # The hook presses its face lightly (a plate standing upright by itself falls to the hook's side when
    # the brace touches it).
    yield from op.move(hooker, 0.3 * speed, p_world_m=op.target[hooker].p_world_m + n_flat * HOOK_PRESS_M)
    op.servo[stopper] = True
    yield from op.move(stopper, 0.4 * speed, p_world_m=op.target[stopper].p_world_m + clear)
    yield from op.move(stopper, 0.7 * speed, p_world_m=brace + clear)
    yield from op.move(stopper, 0.5 * speed, p_world_m=brace)
    # The brace holds still where it is (a servoed brace pushes the leaning plate back off itself).
    op.servo[stopper] = False
    op.correction[stopper] = np.zeros(3)
    op.set_point(stopper, op.target[stopper].point_in_wrist_m)

    # The hook pushes the top edge past upright, onto the brace, watching the plate's lean.
    def lean_onto_brace_rad() -> float:
        up = plate_mid_m(op, plate)[2]
        return float(np.arcsin(np.clip(up @ n_flat, -1.0, 1.0)))

    for _ in range(MAX_PUSHES):
        if lean_onto_brace_rad() >= go.lean_rad - LEAN_TOL_RAD:
            break
        yield from op.move(hooker, 0.15 * speed, p_world_m=op.target[hooker].p_world_m + n_flat * PUSH_STEP_M)
    yield from op.wait(0.3)
    # The hook lets go (off its face first, then up) and comes back over the top edge as a claw.
    op.servo[hooker] = False
    op.correction[hooker] = np.zeros(3)
    # It backs off its face before it opens (uncurling fingers drag the top edge back off the brace), and
    # rises well clear before it crosses over the top edge (an open hand's fingers reach further down).
    yield from op.move(hooker, 0.4 * speed, p_world_m=op.target[hooker].p_world_m - n_flat * 0.025)
    yield from op.move(hooker, 0.3 * speed, shape=hand_shape(hooker, rest=0.0, thumb=0.2))
    yield from op.move(hooker, 0.3 * speed, p_world_m=op.target[hooker].p_world_m - n_flat * 0.02)
    yield from op.move(hooker, 0.6 * speed, p_world_m=op.target[hooker].p_world_m + [0.0, 0.0, 0.12])
    op.set_point(hooker, np.zeros(3))
    claw = rack_claw(op, plate, hooker, rack)
    p_wrist, R = claw.wrist()
    op.servo[hooker] = True
    yield from op.move(
        hooker, 1.0 * speed, p_world_m=p_wrist + [0.0, 0.0, 0.06], R_world=R, shape=claw.shape(0.0, 0.03)
    )
    claw = rack_claw(op, plate, hooker, rack)  # look again: the plate may have settled
    p_wrist, R = claw.wrist()
    yield from op.move(hooker, 0.6 * speed, p_world_m=p_wrist, R_world=R)
    yield from op.wait(0.2)
    yield from op.move(hooker, 0.5 * speed, shape=claw.shape(0.012))
    yield from op.wait(0.2)
    # The brace withdraws.
    yield from op.move(stopper, 0.5 * speed, p_world_m=op.target[stopper].p_world_m + clear)
    yield from set_in_slot(op, hooker, plate, claw, rack, go, speed)


LEAN_TOL_RAD = 0.02
PUSH_STEP_M = 0.004
MAX_PUSHES = 25
"""The hook pushes the plate onto the brace in steps of `PUSH_STEP_M`, at most this many (10 cm)."""


def rack_claw(op: Operator, plate: PlateView, side: str, rack: RackView) -> EdgeClaw:
    """`edge_claw` on the leaning plate, turned so its fingers run along the rack's slots (the rack's y axis)
    and its thumb faces the fingers' middle: closing, the claw turns the plate about its bottom point into
    the slots' direction (the arm cannot turn it about the vertical later, out over the rack)."""
    claw = edge_claw(op, plate, side)
    f = rack.R_world[:, 1] * np.sign(float(rack.R_world[:, 1] @ claw.fingers_dir))
    return dataclasses.replace(claw, fingers_dir=np.array([f[0], f[1], 0.0]), thumb_lateral_m=THUMB_LATERAL_M)


HOOK_PRESS_M = 0.006
"""After easing off, the hook's target goes this far into its face of the plate [m]."""
THUMB_LATERAL_M = float(np.mean(FINGER_Y_M))
"""The rack claw's thumb faces the fingers' middle: a thumb off to one side (the take-out claw's) turns
the standing plate about its bottom point as the claw closes, ~15 degrees off the slot."""
SLOT_TOL_M = 0.004
"""The carried plate's centre is brought over its slot until this close horizontally [m] (the slot leaves
~7 mm either side of a plate)."""
SLOT_ALONG_TOL_M = 0.02
"""... and this close along the slot (the plate spans both pin rows anyway; the floor reaches 5.7 cm)."""
ALONG_AIM_M = 0.02
"""The plate's centre is aimed this far beyond the slot's centre along the slot (rack x) [m]."""
LOOK_GAIN = 0.7
"""Each look moves the hand by this fraction of the plate's offset: the plate swings in the claw (a ~0.6 s
pendulum), and full corrections chased the swing."""
SWING_S = 0.5
"""Wait after each move over the rack for the swing to die down [s]."""
MAX_LOOKS = 6
SEARCH_SHIFTS_M = (0.008, -0.016, 0.024, -0.032)
"""Across-slot moves of a plate held up on the pins, each from the last (+8, -8, +16, -16 mm about the
slot)."""
SEARCH_ABOVE_M = 0.015
"""A plate whose bottom stays this far above where the claw lowered it to is held up on the pins [m]."""
"""Looks (and corrections) over the slot before the plate goes down to just above the pins."""


def set_in_slot(
    op: Operator, side: str, plate: PlateView, claw: EdgeClaw, rack: RackView, go: RackTry, speed: float
) -> Iterator[None]:
    """`side` holds `plate` in `claw`: lift it clear of the pins, carry it over slot `go.slot` and lower it
    in, looking at the plate (not the hand: it swings in the claw) and correcting; open the claw and rise.

    The plate goes in at the yaw the claw took it with (within ~10 degrees of the slot's): the arm does not
    turn the hand about the vertical that far out (a target turned by the yaw error left the wrist where it
    was and dragged the plate off the slot), and the rubric's racked plate may lean on the pins."""
    # Aim a little beyond the slot's centre along it: the arm, reaching this far out, pulls the plate in
    # towards the robot as it lowers it (by ~4 cm on seed 0).
    slot = rack.slot_world_m(go.slot) + rack.R_world[:, 0] * ALONG_AIM_M

    def bottom_z() -> float:
        c, _, up = plate_mid_m(op, plate)
        return float((c - up * plate.radius_m)[2])

    def error() -> np.ndarray:
        """(3,) horizontal offset of the slot's centre from the plate's [m]."""
        return (slot - plate_mid_m(op, plate)[0]) * [1.0, 1.0, 0.0]

    def look_and_correct(looks: int) -> Iterator[None]:
        for _ in range(looks):
            err = error()
            across, along = np.abs(rack.R_world.T @ err)[[1, 0]]
            if across < SLOT_TOL_M and along < SLOT_ALONG_TOL_M:
                return
            t = op.target[side]
            yield from op.move(side, 0.5 * speed, p_world_m=t.p_world_m + LOOK_GAIN * err)
            yield from op.wait(SWING_S)

    def lower_to(z_bottom: float, duration_s: float) -> Iterator[None]:
        dz = z_bottom - bottom_z()
        yield from op.move(side, duration_s, p_world_m=op.target[side].p_world_m + [0.0, 0.0, dz])

    yield from lower_to(rack.pin_top_m + 0.04, 1.0 * speed)
    yield from op.move(side, go.carry_s * speed, p_world_m=op.target[side].p_world_m + error())
    yield from op.wait(SWING_S)
    yield from look_and_correct(MAX_LOOKS)
    yield from lower_to(rack.pin_top_m + 0.01, 0.5 * speed)
    yield from look_and_correct(go.settle_looks)
    down = rack.floor_top_m + go.drop_m
    yield from lower_to(down, 1.2 * speed)
    # A plate held up on the pins (it came down off the slot, or turned) is lifted and set down again a
    # little to either side, as a person feels for the gap.
    across = rack.R_world[:, 1]
    for shift in SEARCH_SHIFTS_M:
        yield from op.wait(0.2)
        if bottom_z() < down + SEARCH_ABOVE_M:
            break
        op.correction[side] = np.zeros(3)  # blocked, the servo pushed on: start from where the hand is
        op.set_point(side, op.target[side].point_in_wrist_m)
        yield from lower_to(rack.pin_top_m + 0.01, 0.4 * speed)
        yield from op.move(side, 0.4 * speed, p_world_m=op.target[side].p_world_m + across * shift)
        yield from op.wait(0.2)
        yield from lower_to(down, 0.8 * speed)
    yield from op.wait(0.3)
    yield from op.move(side, 0.4 * speed, shape=claw.shape(0.0, 0.03))
    yield from op.move(side, 0.6 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.06])


def rack_try(op: Operator, rack: RackView, side: str) -> RackTry:
    """A slot on the carrying hand `side`'s half of the rack that no plate stands in, and the hand-over's
    moves, from the seed."""
    own = [k for k, y in enumerate(rack.slot_y_m) if (y > 0) == (side == "left")]
    taken = set()
    for o in op.scene.objects:
        if o.free and o.body.startswith("plate_"):
            p_rack = rack.R_world.T @ (op.body_pose(o.body)[0] - rack.p_world_m)
            taken |= {k for k in own if abs(p_rack[1] - rack.slot_y_m[k]) < 0.03 and abs(p_rack[0]) < 0.1}
    free = [k for k in own if k not in taken] or own
    return RackTry(
        slot=int(op.rng.choice(free)),
        brace_up_m=float(op.rng.uniform(-0.01, 0.02)),
        lean_rad=float(np.radians(op.rng.uniform(8.0, 12.0))),
        settle_looks=int(op.rng.integers(2, 4)),
        drop_m=float(op.rng.uniform(0.005, 0.015)),
        carry_s=float(op.rng.uniform(2.0, 2.6)),
    )
