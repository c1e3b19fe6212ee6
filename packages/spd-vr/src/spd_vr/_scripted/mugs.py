"""Mugs: lift a mug, hand it over to the other hand, hang it by its handle on the mug tree.

An operator script (see `spd_vr._scripted.operator`): a generator yielding once per 60 Hz tick. It looks at
the scene (object poses from the sim), chooses with its own randomness (`op.rng`, from the episode seed) and
moves its hands; only wrist poses and hand keypoints leave it, through the retargeter.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np

from spd_vr._scripted.operator import SIDES, Operator, hand_shape, rot_axis, rot_z


@dataclasses.dataclass(frozen=True)
class MugView:
    """What the operator knows about the mug: its body name, size [m] and handle (from the task sample)."""

    body: str
    radius_m: float
    height_m: float
    handle_reach_m: float
    handle_half_height_m: float


def _mug_view(op: Operator) -> MugView:
    name = next(o.body for o in op.scene.objects if o.body.startswith("mug_"))
    v = op.scene.sample.values
    height = float(v[f"{name}/height_m"])
    return MugView(
        body=name,
        radius_m=float(v[f"{name}/radius_m"]),
        height_m=height,
        handle_reach_m=float(v[f"{name}/handle_reach_m"]),
        handle_half_height_m=float(v[f"{name}/handle_half_height_fraction"]) * height,
    )


_CALIBRATION: dict[str, object] = {}
"""The retargeter's nominal hand calibration per side, built on first use."""


def tips_shape(side: str, tips_wrist_m: np.ndarray, base: np.ndarray | None = None) -> np.ndarray:
    """Palm-frame keypoints (25, 3) [m] that put the robot's five fingertips (thumb..pinky) at `tips_wrist_m`.

    Like an operator shaping their fingers while watching the robot hand: the fingertip keypoints go
    where the retargeter's nominal calibration (an affine map per digit, operator palm frame -> robot wrist
    frame) sends them onto the targets; the other keypoints stay those of `base` (default a half-closed hand).
    """
    from spd_retarget import FINGERTIP_KEYPOINTS, nominal_calibration

    cal = _CALIBRATION.get(side)
    if cal is None:
        cal = _CALIBRATION[side] = nominal_calibration(side)
    out = (hand_shape(side, rest=0.5) if base is None else base).copy()
    targets = np.asarray(tips_wrist_m, float)
    for d, row in enumerate(FINGERTIP_KEYPOINTS):
        out[row] = np.linalg.solve(cal.A[d], targets[d] - cal.b[d])
    return out


def _flat(v: np.ndarray) -> np.ndarray:
    out = np.array([v[0], v[1], 0.0])
    return out / np.linalg.norm(out)


FINGER_Y_M = (0.025, 0.0, -0.022, -0.043)
"""Lateral position (wrist frame y, right hand) of the index..pinky fingertips."""


@dataclasses.dataclass(frozen=True)
class Claw:
    """A top claw on the mug's rim, in world coordinates: the thumb on the near wall, the fingers on the far
    wall (along `fingers_dir`), `depth_m` below the rim; fingers beside the mug are tucked away."""

    side: str
    radius_m: float
    rim_m: np.ndarray
    """(3,) the mug's axis at the rim."""
    fingers_dir: np.ndarray
    """(3,) horizontal unit vector from the near wall to the far wall."""
    lateral_dir: np.ndarray
    """(3,) horizontal unit vector, the wrist frame's +y."""
    center_y_m: float
    """The mug's axis in the wrist frame's y."""
    finger_depth_m: float = 0.04
    thumb_depth_m: float = 0.033
    thumb_y_m: float = 0.02

    def tips_world(self, squeeze_m: float, open_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(5, 3) world fingertip targets on the wall (`squeeze_m` inside it, or `open_m` outside it), and
        (5,) bool: which digits take part (False: tucked)."""
        mirror = 1.0 if self.side == "right" else -1.0
        r = self.radius_m + open_m - squeeze_m
        down = np.array([0.0, 0.0, -1.0])
        out = np.zeros((5, 3))
        used = np.ones(5, bool)
        ty = mirror * self.thumb_y_m
        out[0] = (
            self.rim_m
            + self.thumb_depth_m * down
            - self.fingers_dir * np.sqrt(max(r**2 - ty**2, 1e-6))
            + self.lateral_dir * ty
        )
        for k, y in enumerate(FINGER_Y_M):
            dy = mirror * y - self.center_y_m
            if abs(dy) > 0.85 * self.radius_m:  # a finger beside the mug would push it sideways
                used[1 + k] = False
                continue
            out[1 + k] = (
                self.rim_m
                + self.finger_depth_m * down
                + self.fingers_dir * np.sqrt(max(r**2 - dy**2, 1e-6))
                + self.lateral_dir * dy
            )
        return out, used

    def shape(
        self, p_wrist: np.ndarray, R_wrist: np.ndarray, squeeze_m: float, open_m: float = 0.0
    ) -> np.ndarray:
        """Keypoints for the claw with the wrist at (`p_wrist`, `R_wrist`); tucked fingers curl up."""
        return tips_shape(self.side, self.local_tips(p_wrist, R_wrist, squeeze_m, open_m))

    def local_tips(
        self, p_wrist: np.ndarray, R_wrist: np.ndarray, squeeze_m: float, open_m: float = 0.0
    ) -> np.ndarray:
        """(5, 3) fingertip targets in the wrist frame of the wrist pose (`p_wrist`, `R_wrist`)."""
        tips, used = self.tips_world(squeeze_m, open_m)
        local = (tips - p_wrist) @ R_wrist
        mirror = 1.0 if self.side == "right" else -1.0
        for k, y in enumerate(FINGER_Y_M):
            if not used[1 + k]:
                local[1 + k] = [0.021, mirror * y, 0.053]
        return local


def palm_down_frame(yaw_rad: float) -> np.ndarray:
    """Palm down (wrist x = world -z), fingers horizontal at world yaw `yaw_rad`."""
    x = np.array([0.0, 0.0, -1.0])
    z = np.array([np.cos(yaw_rad), np.sin(yaw_rad), 0.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


@dataclasses.dataclass(frozen=True)
class ClawTry:
    """One way to take the rim: hand pitch [rad] (fingers down) and the finger / thumb depths below the rim [m]."""

    pitch_rad: float
    finger_depth_m: float
    thumb_depth_m: float


CLAW_TRIES = (ClawTry(0.0, 0.038, 0.033), ClawTry(0.3, 0.04, 0.033), ClawTry(0.15, 0.042, 0.035))
"""Grasps tried in order until the mug comes up with the hand."""

RIM_CLEARANCE_M = 0.007
"""Palm surface above the rim."""
SQUEEZE_M = 0.012
"""Fingertip targets this far inside the wall: the press that holds the mug."""
LIFTED_M = 0.035
"""The mug's middle rose this far after a 10 cm lift of the hand (which lags under load): it came along."""


def _claw_yaw(handle_yaw_rad: float, side: str) -> float:
    """Fingers' world yaw for a claw: the handle to one side of the hand (75-125 deg from the fingers, clear
    of the thumb and the fingers), nearest to the hand's natural reach (slightly inwards)."""
    natural = 0.3 if side == "right" else -0.3
    psis = np.radians(np.r_[np.arange(75, 126, 5), -np.arange(75, 126, 5)])
    cands = [float(np.angle(np.exp(1j * (handle_yaw_rad - psi)))) for psi in psis]
    return min(cands, key=lambda c: abs(c - natural))


def claw_plan(op: Operator, side: str, mug: MugView, attempt: ClawTry) -> tuple[np.ndarray, np.ndarray, Claw]:
    """(wrist position (3,), wrist orientation (3, 3), Claw) of a top claw on the mug as it stands now."""
    p_mug, R_mug = op.body_pose(mug.body)
    handle = _flat(R_mug[:, 0])
    yaw = _claw_yaw(float(np.arctan2(handle[1], handle[0])), side)
    R0 = palm_down_frame(yaw)
    R = rot_axis(R0[:, 1], attempt.pitch_rad) @ R0
    rim = p_mug + np.array([0.0, 0.0, mug.height_m])
    f = R0[:, 2]
    claw = Claw(side, mug.radius_m, rim, f, R0[:, 1], 0.0, attempt.finger_depth_m, attempt.thumb_depth_m)
    # The mug's axis along the fingers (wrist z) as far out as the thumb (z <= 0.105) and the fingertips
    # (z <= 0.175 at this depth) reach; the knuckles (wrist (0.02, 0, 0.09)) keep their place when pitched.
    z_axis = min(0.105, 0.175 - 2 * mug.radius_m) + mug.radius_m
    knuckle_in_wrist = np.array([0.02, 0.0, 0.09])
    knuckle_world = rim + np.array([0.0, 0.0, RIM_CLEARANCE_M]) - f * (z_axis - 0.09)
    return knuckle_world - R @ knuckle_in_wrist, R, claw


def claw_grasp(op: Operator, side: str, mug: MugView, attempt: ClawTry, speed: float) -> Iterator[None]:
    """Take the mug's rim in a top claw with `side` (approach from above, fingers round the walls, squeeze)."""
    p_grasp, R, claw = claw_plan(op, side, mug, attempt)
    mirror = 1.0 if side == "right" else -1.0
    op.set_point(side, np.zeros(3))
    op.servo[side] = True
    local = claw.local_tips(p_grasp, R, 0.0, open_m=0.03)
    local[1:, 0] = 0.015  # fingers straight over the rim
    local[0] = [0.025, 0.1 * mirror, 0.094]  # thumb out to the side, clear of the rim
    yield from op.move(
        side, 1.5 * speed, p_world_m=p_grasp + [0, 0, 0.06], R_world=R, shape=tips_shape(side, local)
    )
    yield from op.move(side, 0.8 * speed, p_world_m=p_grasp)
    yield from op.wait(0.6)
    yield from op.move(side, 0.5 * speed, shape=claw.shape(p_grasp, R, 0.0, open_m=0.022))
    yield from op.move(side, 0.6 * speed, shape=claw.shape(p_grasp, R, SQUEEZE_M))
    yield from op.wait(0.3)


def mug_lift(op: Operator) -> Iterator[None]:
    """Lift the mug in a top claw on its rim (rubric stage 1 of 3), retrying other claws if it stays down.

    The hand on the mug's side comes down palm first over the opening, fingers yawed so the handle is beside
    the hand, thumb on the near wall and the fingers on the far wall, a few cm below the rim; it squeezes,
    lifts 10 cm and looks: if the mug did not come along (and still stands), it opens, rises and tries the
    next claw. Then it sets the mug down upright for the other hand, which takes it in the same claw and lifts
    it (`table_hand_over`, stage 2), and hangs it on the tree (`hang`, stage 3).
    """

    rng = op.rng
    mug = _mug_view(op)
    # The hand whose claw lies nearer its side of the body (a wrist reaching across the middle lags).
    inward = {s: abs(claw_plan(op, s, mug, CLAW_TRIES[0])[0][1] - op.home[s].p_world_m[1]) for s in SIDES}
    side = min(SIDES, key=inward.__getitem__)
    speed = float(rng.uniform(0.9, 1.2))
    if (yield from claw_take(op, side, mug, speed)):
        yield from table_hand_over(op, mug, side, speed)
    yield from op.wait(0.5)


def claw_take(
    op: Operator, side: str, mug: MugView, speed: float, tries: tuple[ClawTry, ...] = CLAW_TRIES
) -> Iterator[None]:
    """Take the standing mug in a top claw with `side` and lift it 10 cm, trying the claws `tries` in turn;
    returns (generator return value) whether the mug came up with the hand."""
    from spd_sim import hands_touching

    def middle_z() -> float:
        p, R = op.body_pose(mug.body)
        return float((p + R @ [0.0, 0.0, 0.5 * mug.height_m])[2])

    for attempt in tries:
        if op.body_pose(mug.body)[1][2, 2] < 0.9:
            break  # knocked over: no claw from above
        z0 = middle_z()
        yield from claw_grasp(op, side, mug, attempt, speed)
        yield from op.move(side, 1.5 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.10])
        yield from op.wait(0.5)
        if middle_z() > z0 + LIFTED_M and side in hands_touching(op.scene, mug.body):
            return True
        # Let go, rise clear of the mug and look again.
        release = hand_shape(side, rest=0.0, thumb=0.2)
        yield from op.move(side, 0.5 * speed, shape=release)
        yield from op.move(side, 0.8 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.03])
        yield from op.wait(0.5)
    return False


SET_DOWN_X_M = 0.34
"""Where the giver sets the mug down for the taker: world x [m] ..."""
SET_DOWN_OUT_M = 0.10
"""... this far to the taker's side of the midline (world |y|) [m]."""
CARRY_BOTTOM_Z_M = 0.12
"""The giver carries the mug with its underside this high above the table [m]."""


def table_hand_over(op: Operator, mug: MugView, giver: str, speed: float) -> Iterator[None]:
    """Rubric stage 2 through the table, then stage 3: the giver carries the mug to the taker's side and sets
    it down upright (lowers it to just above the table, opens the claw radially so no finger pushes the wall,
    rises, opens and goes home); the taker takes it in a top claw (`claw_take`, lifting it: handed over) and
    hangs it (`hang`). The palm-up hand-over (`hand_over`) counts stage 2 too but drops the mug off the palm
    on most seeds, so no claw can take it for the hang."""
    taker = "left" if giver == "right" else "right"
    out = 1.0 if taker == "left" else -1.0  # the taker's side (world y)
    spot = np.array([SET_DOWN_X_M, SET_DOWN_OUT_M * out, 0.0])
    yield from set_down(op, mug, giver, spot, speed)
    if (yield from claw_take(op, taker, mug, speed)):
        yield from hang(op, mug, taker, speed)


def set_down(
    op: Operator,
    mug: MugView,
    giver: str,
    spot: np.ndarray,
    speed: float,
    carry_bottom_z_m: float = CARRY_BOTTOM_Z_M,
) -> Iterator[None]:
    """Carry the mug held in `giver`'s top claw with its underside `carry_bottom_z_m` [m] up to above `spot`
    (world, on the table), set it down upright there (lower it to just above the table, open the claw
    radially so no finger pushes the wall, rise, open) and bring the hand home."""
    p_mug, _ = op.body_pose(mug.body)
    carry = spot + [0.0, 0.0, carry_bottom_z_m]
    yield from op.move(giver, 1.6 * speed, p_world_m=op.target[giver].p_world_m + (carry - p_mug))
    yield from op.wait(0.6)
    p_mug, _ = op.body_pose(mug.body)
    yield from op.move(
        giver, 1.2 * speed, p_world_m=op.target[giver].p_world_m + (spot + [0, 0, 0.015] - p_mug)
    )
    yield from op.wait(0.3)
    p_mug, _ = op.body_pose(mug.body)
    yield from op.move(
        giver, 0.8 * speed, p_world_m=op.target[giver].p_world_m + [0.0, 0.0, 0.004 - p_mug[2]]
    )
    yield from op.wait(0.4)
    p_plan, R_plan, claw = claw_plan(op, giver, mug, CLAW_TRIES[0])
    yield from op.move(giver, 0.8 * speed, shape=claw.shape(p_plan, R_plan, 0.0, open_m=0.025))
    yield from op.wait(0.2)
    yield from op.move(giver, 1.0 * speed, p_world_m=op.target[giver].p_world_m + [0.0, 0.0, 0.06])
    yield from op.move(giver, 0.5 * speed, shape=hand_shape(giver, rest=0.0, thumb=0.2))
    home = op.home[giver]
    yield from op.move(giver, 1.2 * speed, p_world_m=home.p_world_m, R_world=home.R_world, shape=home.shape)


HANDOVER_X_M = 0.30
"""The hand-over point's world x [m]: the mug's underside centre is brought here."""
HANDOVER_OUT_M = 0.07
"""... this far to the taker's side of the midline (world |y|) [m] ..."""
HANDOVER_BOTTOM_Z_M = 0.16
"""... and this high above the table [m]: where the taker's palm turns up with the fingers across."""
HANDOVER_INWARD_RAD = np.radians(115.0)
"""The taker's fingers point this far round from forward towards the midline (palm up): the wrist turns
palm up there (checked: within ~1 cm / 10 deg of the target), not with the fingers forward (wrist roll limit)."""
PALM_SPOT_M = np.array([0.03, 0.0, 0.06])
"""Where the mug's underside centre sits on the taker's palm, in its wrist frame (x volar, z fingers)."""


def side_rotation(side: str, pitch_rad: float) -> np.ndarray:
    """Palm facing the robot's midline, fingers forward (+x), pitched `pitch_rad` down; thumb up."""
    if side == "right":
        x, y = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    else:
        x, y = np.array([0.0, -1.0, 0.0]), np.array([0.0, 0.0, -1.0])
    R = np.stack([x, y, np.cross(x, y)], axis=1)
    return rot_axis(x, -pitch_rad if side == "left" else pitch_rad) @ R


def palm_up_rotation(side: str, yaw_rad: float = 0.0) -> np.ndarray:
    """Palm up (wrist x = world +z), fingers horizontal at world yaw `yaw_rad`."""
    sign = 1.0 if side == "right" else -1.0
    return rot_z(yaw_rad) @ rot_axis(np.array([1.0, 0.0, 0.0]), sign * np.pi / 2) @ side_rotation(side, 0.0)


def hand_over(op: Operator, mug: MugView, giver: str, speed: float) -> Iterator[None]:
    """Rubric stage 2: the giver brings the mug to the taker's side; the taker turns its palm up (fingers
    across, towards the midline) and comes up under the mug's underside; the giver lowers it onto the palm,
    opens and lifts away; the taker's fingers curl up round the bottom."""
    from spd_sim import hands_touching

    taker = "left" if giver == "right" else "right"
    out = 1.0 if taker == "left" else -1.0  # the taker's side (world y)
    spot = np.array([HANDOVER_X_M, HANDOVER_OUT_M * out, HANDOVER_BOTTOM_Z_M])
    p_mug, _ = op.body_pose(mug.body)
    yield from op.move(giver, 1.6 * speed, p_world_m=op.target[giver].p_world_m + (spot - p_mug))
    yield from op.wait(0.6)
    yaw = HANDOVER_INWARD_RAD * -out
    op.set_point(taker, PALM_SPOT_M)
    op.servo[taker] = True
    yield from op.move(taker, 0.5 * speed, shape=hand_shape(taker, rest=0.2, thumb=0.2))
    below = spot + [0.0, 0.0, -0.06]
    yield from op.move(
        taker,
        1.5 * speed,
        p_world_m=below + [0.0, 0.06 * out, -0.03],
        R_world=rot_z(yaw) @ side_rotation(taker, 0.0),
    )
    yield from op.move(taker, 1.2 * speed, p_world_m=below, R_world=palm_up_rotation(taker, yaw))
    yield from op.wait(0.4)
    # Up under the mug until the palm touches its underside (it sees where the mug is now).
    for _ in range(3):
        p_mug, _ = op.body_pose(mug.body)
        yield from op.move(taker, 0.8 * speed, p_world_m=p_mug + [0.0, 0.0, 0.004])
        yield from op.wait(0.2)
        if taker in hands_touching(op.scene, mug.body):
            break
    yield from op.wait(0.3)
    # Set it down on the palm, let go, lift away.
    yield from op.move(giver, 0.4 * speed, p_world_m=op.target[giver].p_world_m + [0.0, 0.0, -0.006])
    yield from op.move(giver, 0.6 * speed, shape=hand_shape(giver, rest=0.0, thumb=0.2))
    yield from op.move(taker, 0.6 * speed, shape=hand_shape(taker, rest=0.4, thumb=0.35))
    yield from op.move(giver, 0.8 * speed, p_world_m=op.target[giver].p_world_m + [0.0, -0.04 * out, 0.07])
    yield from op.wait(1.0)


@dataclasses.dataclass(frozen=True)
class HookPlan:
    """How to hang the mug on one hook: the hook's root / tip (world) [m] and the hand's yaw turn [rad]."""

    hook: int
    root_m: np.ndarray
    tip_m: np.ndarray
    turn_rad: float
    """Turn the holding hand (and the mug) this much about world z so the handle is square to the hook."""
    handle_dir: np.ndarray
    """(3,) horizontal unit vector: the handle's direction once turned."""


def _handle_inside_m(op: Operator, mug: MugView) -> tuple[float, float, float]:
    """(x of the opening's middle, z of its middle, z under the top bar) in the mug frame [m]."""
    from spd_sim.assets import mugs as mug_assets

    v = op.scene.sample.values
    params = mug_assets.MugParams(
        mug.radius_m,
        mug.height_m,
        0.004,
        str(v[f"{mug.body}/handle_shape"]),
        mug.handle_reach_m,
        mug.handle_half_height_m,
        float(v[f"{mug.body}/handle_bar_m"]),
        0.3,
        0.5,
        (1, 1, 1, 1),
    )
    pts = mug_assets.handle_points_m(params)
    bar = params.handle_bar_m
    x_mid = 0.5 * (mug.radius_m + pts[:, 0].max() - bar)
    top = pts[:, 2].max() - bar
    bottom = pts[:, 2].min() + bar
    return x_mid, 0.5 * (top + bottom), top


def hook_plans(op: Operator, mug: MugView, side: str) -> list[HookPlan]:
    """Ways to hang the mug held by `side`: per hook and handle side, the turn, nearest first; a way whose
    mug body would meet the pole or another hook is left out."""
    from spd_sim.assets import mugs as mug_assets

    p_tree, R_tree = op.body_pose(mug_assets.TREE_NAME)
    _, R_mug = op.body_pose(mug.body)
    handle_now = _flat(R_mug[:, 0])
    yaw_now = float(np.arctan2(handle_now[1], handle_now[0]))
    x_mid, _, _ = _handle_inside_m(op, mug)
    segs = [
        (p_tree + R_tree @ a, p_tree + R_tree @ b)
        for a, b in (mug_assets.hook_segment_m(*h) for h in mug_assets.HOOKS)
    ]
    out = []
    for k, (root, tip) in enumerate(segs):
        d = _flat(tip - root)
        for sign in (1.0, -1.0):
            h = rot_z(sign * np.pi / 2) @ d
            turn = float(np.angle(np.exp(1j * (np.arctan2(h[1], h[0]) - yaw_now))))
            axis = (root + 0.6 * (tip - root)) - h * x_mid
            clear = np.linalg.norm((axis - p_tree)[:2]) > mug.radius_m + mug_assets.POLE_RADIUS_M + 0.003
            for j, (r2, t2) in enumerate(segs):
                if j == k:
                    continue
                for s in np.linspace(0, 1, 8):
                    q = r2 + s * (t2 - r2)
                    if (
                        -0.3 * mug.height_m < axis[2] - q[2] < 0.8 * mug.height_m
                        and np.linalg.norm((q - axis)[:2]) < mug.radius_m + 0.005
                    ):
                        clear = False
            if clear:
                out.append(HookPlan(k, root, tip, turn, h))
    return sorted(out, key=lambda p: abs(p.turn_rad))


def hang(op: Operator, mug: MugView, side: str, speed: float) -> Iterator[None]:
    """Rubric stage 3 with the mug in `side`'s top claw (the taker's, after `table_hand_over`): turn it so the
    handle is square to a hook, bring the handle's opening in front of the hook's tip, slide it along the hook
    towards the pole, lower the top bar onto the hook, open and lift away."""
    from spd_sim import hands_touching

    plans = hook_plans(op, mug, side)
    if not plans:
        return
    plan = plans[0]
    x_mid, z_mid, z_top = _handle_inside_m(op, mug)
    t = op.target[side]
    yield from op.move(
        side, 1.2 * speed, R_world=rot_z(plan.turn_rad) @ t.R_world, p_world_m=t.p_world_m + [0, 0, 0.05]
    )
    along = (plan.tip_m - plan.root_m) / np.linalg.norm(plan.tip_m - plan.root_m)

    def opening_world() -> np.ndarray:
        p, R = op.body_pose(mug.body)
        return p + R @ np.array([x_mid, 0.0, z_mid])

    def bring(goal: np.ndarray, duration_s: float, looks: int) -> Iterator[None]:
        for _ in range(looks):
            if side not in hands_touching(op.scene, mug.body):
                return  # dropped: nothing to bring
            yield from op.move(
                side, duration_s, p_world_m=op.target[side].p_world_m + (goal - opening_world())
            )
            yield from op.wait(0.3)
            duration_s = 0.5 * speed

    start = plan.tip_m + 0.04 * along
    # Up first where it is, then across: a straight path from low down passes under the other hooks.
    rise = np.r_[opening_world()[:2], start[2] + 0.03]
    yield from bring(rise, 1.0 * speed, 1)
    yield from bring(start + [0.0, 0.0, 0.03], 1.6 * speed, 2)
    yield from bring(start, 0.8 * speed, 3)
    yield from bring(plan.root_m + 0.55 * (plan.tip_m - plan.root_m), 2.0 * speed, 3)
    drop = (z_top - z_mid) - 0.0045 - 0.002
    yield from op.move(side, 0.8 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, -drop])
    yield from op.wait(0.3)
    yield from op.move(side, 0.6 * speed, shape=hand_shape(side, rest=0.0, thumb=0.2))
    yield from op.move(side, 0.8 * speed, p_world_m=op.target[side].p_world_m + [0.0, 0.0, 0.06])
    yield from op.wait(1.0)
