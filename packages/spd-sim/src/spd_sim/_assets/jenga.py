"""Jenga bricks: a standard 54-brick tower (18 layers of 3) and other layouts of the same bricks.

Brick nominal size 75 x 25 x 15 mm (length x width x height), beech wood about 650 kg/m^3 (~18 g).

Contact pads (`BrickContacts.PADS`, the default): MuJoCo's box-box collider puts 4 contacts at the corners of
every crossing of two bricks, so a 54-brick tower carries ~600 contacts and the no-slip pass (whose cost grows
with the square of the contacts per body) dominates the step. A padded brick is its box, shortened by
`PAD_PROTRUSION_M` at the bottom, plus 6 small spheres under its bottom face: 2 under each of the 3 places where a
brick of the layer below crosses it (across the width, near the long edges). The pads touch only brick boxes,
so a tower stands on 2 contacts per crossing (~300 in all) while the brick's envelope, mass and friction are
unchanged; anything else (the table, a hand, a brick lying at any other angle) meets the box as before. Pads
are stiff (time constant `PAD_TIMECONST_S`, impedance `PAD_SOLIMP`) so a loaded pad sinks less than half the 1 mm
protrusion and the boxes of stacked bricks stay apart. `BrickContacts.BOX` is the plain box (the reference the tests
compare with); `BrickContacts.NAIVE` is issue 18's deliberately naive reference (plain boxes 0.98 of the nominal width
and height, MuJoCo's default contact softness), for `spd bench sim` only.

Settling: a freshly built tower drops onto its pads and leans to rest; while it moves it costs ~2 ms a step, once
asleep (`PhysicsOptions.sleep`) nothing. Two choices make it come to rest in ~0.3 s instead of 0.5-1.2 s (issue 18,
measured in spd-sim's README): the bricks' height tolerance is +-0.1 mm (`HEIGHT_TOLERANCE_M`; length and width keep
+-0.4 mm), so a brick rocks less on uneven supports, and the pads are damped at twice critical (`PAD_DAMPRATIO`).
"""

from __future__ import annotations

import dataclasses
import enum

import mujoco
import numpy as np

from spd_sim._sampling import Sampler

BRICK_SIZE_M = (0.075, 0.025, 0.015)
N_LAYERS = 18
BRICKS_PER_LAYER = 3
N_BRICKS = N_LAYERS * BRICKS_PER_LAYER  # 54
WOOD_COLORS = ((0.87, 0.72, 0.53), (0.80, 0.64, 0.45), (0.91, 0.78, 0.60), (0.76, 0.60, 0.42))
SIZE_TOLERANCE_M = 4e-4
"""Manufacturing tolerance of a brick's length and width, +- per brick."""
HEIGHT_TOLERANCE_M = 1e-4
"""Tolerance of a brick's height, +- per brick: what decides which bricks of a tower carry load (a brick resting on
two of its three supports is loose). +-0.4 mm made a fresh tower rock for up to 1.2 s and lean ~8-12 mm."""
NAIVE_SCALE = 0.98
"""Issue 18's naive reference: every brick a plain box of 0.98 x the nominal width and height."""
LAYER_GAP_M = 1e-4
"""Vertical gap between layers at build time, so nothing starts in penetration."""
ACROSS_GAP_M = 5e-4
"""Gap between neighbouring bricks of a layer (centres `BRICK_SIZE_M[1] + ACROSS_GAP_M` apart)."""
PAD_RADIUS_M = 2e-3
PAD_PROTRUSION_M = 1e-3
"""How far the pads reach below the (shortened) box: the gap between the boxes of two stacked bricks. A loaded pad
sinks up to ~0.35 mm (`PAD_SOLIMP`), so the boxes keep >= 0.6 mm apart and a standing tower touches only pads."""
PAD_TIMECONST_S = 0.005
"""Pad contact stiffness (MuJoCo solref time constant; >= 2 timesteps at 480 Hz). MuJoCo's default 0.02 lets a
loaded pad sink ~0.5 mm, so the boxes would touch again and the tower would carry both contact sets."""
PAD_DAMPRATIO = 2.0
"""Pad contact damping ratio (MuJoCo solref's second number; 1 = critical). 2: a fresh tower (seeds 0-5) is asleep
after 0.25-0.42 s instead of 0.5-1.2 s (critical); 3 and 4 give 0.4 and 0.53 s (overdamped pads creep back slower)."""
PAD_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
"""Pad contact impedance: harder than MuJoCo's default (0.9, 0.95). With half the contacts of a box crossing, each
pad carries twice the load, and soft friction lets a tower creep along the bricks (~3 mm in 10 s with the default
impedance). (0.99, 0.999), the first pads' value, made Newton need ~16 iterations on a pushed tower (with no-slip's
correction as the next step's warm start) against ~9-10 here: measured in spd-sim's README, issue 18."""
PAD_SOLMIX = 1e3
"""Pads' solref and solimp win when mixed with a brick box's default one (MuJoCo weighs solref by solmix)."""
PAD_POSITIONS_M = tuple(
    (x, y)
    for x in (-(BRICK_SIZE_M[1] + ACROSS_GAP_M), 0.0, BRICK_SIZE_M[1] + ACROSS_GAP_M)
    for y in (-1.0, 1.0)
)
"""Pad (x along the length, sign of y across the width) in the brick frame: under the centre line of each of
the three bricks a tower layer below crosses; y is scaled to the brick's half width less the pad radius."""
BRICK_CONTYPE = 1
"""Collision bits: boxes collide with everything (bit 0) and accept pads (bit 1); pads only touch boxes."""
PAD_CONTYPE = 2


class BrickContacts(enum.Enum):
    PADS = "pads"
    BOX = "box"
    NAIVE = "naive"


@dataclasses.dataclass(frozen=True)
class BrickParams:
    """Per-brick physical parameters; sizes in metres (full extents), mass in kg."""

    size_m: tuple[float, float, float]
    mass_kg: float
    friction: float
    rgba: tuple[float, float, float, float]


def sample_brick(sampler: Sampler, key: str, shared_friction: float) -> BrickParams:
    """Size within `SIZE_TOLERANCE_M` (length, width) and `HEIGHT_TOLERANCE_M` of nominal, density 590-710 kg/m^3,
    friction +-10% around the tower's shared value."""
    tol_m = (SIZE_TOLERANCE_M, SIZE_TOLERANCE_M, HEIGHT_TOLERANCE_M)
    tol = sampler.uniform_vec(f"{key}/size_tol_m", [-t for t in tol_m], list(tol_m))
    size = tuple(float(s + t) for s, t in zip(BRICK_SIZE_M, tol, strict=True))
    volume = size[0] * size[1] * size[2]
    mass = sampler.uniform(f"{key}/density_kg_m3", 590.0, 710.0) * volume
    friction = shared_friction * sampler.uniform(f"{key}/friction_scale", 0.9, 1.1)
    color = WOOD_COLORS[sampler.integer(f"{key}/color", 0, len(WOOD_COLORS))]
    return BrickParams(size_m=size, mass_kg=mass, friction=friction, rgba=(*color, 1.0))


def add_brick(
    spec: mujoco.MjSpec,
    name: str,
    params: BrickParams,
    pos_m: np.ndarray,
    yaw_rad: float,
    contacts: BrickContacts = BrickContacts.PADS,
) -> mujoco.MjsBody:
    """A free brick body lying flat (long axis along its local x), rotated by `yaw_rad` about world z.

    The body frame is the centre of the brick's full envelope `params.size_m` in both contact models."""
    body = spec.worldbody.add_body(
        name=name, pos=list(pos_m), quat=[np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)]
    )
    body.add_freejoint(name=f"{name}_free")
    length, width, height = params.size_m
    friction = [params.friction, 0.005, 0.0001]
    if contacts is BrickContacts.NAIVE:
        width, height = NAIVE_SCALE * BRICK_SIZE_M[1], NAIVE_SCALE * BRICK_SIZE_M[2]
    pads = contacts is BrickContacts.PADS
    shorten = PAD_PROTRUSION_M if pads else 0.0
    body.add_geom(
        name=f"{name}_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[length / 2, width / 2, (height - shorten) / 2],
        pos=[0.0, 0.0, shorten / 2],
        mass=params.mass_kg,
        rgba=list(params.rgba),
        friction=friction,
        contype=BRICK_CONTYPE,
        conaffinity=BRICK_CONTYPE | PAD_CONTYPE,
        condim=3,  # sliding friction only: torsional friction (condim 4) adds a row per contact (~1.4x slower
        # on the tower) and wooden bricks pivot freely enough without it
    )
    if pads:
        z = -height / 2 + PAD_RADIUS_M
        for k, (x, sign) in enumerate(PAD_POSITIONS_M):
            body.add_geom(
                name=f"{name}_pad{k}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[PAD_RADIUS_M, 0.0, 0.0],
                pos=[x, sign * (width / 2 - PAD_RADIUS_M), z],
                mass=0.0,
                friction=friction,
                contype=PAD_CONTYPE,
                conaffinity=0,
                condim=3,
                solref=[PAD_TIMECONST_S, PAD_DAMPRATIO],
                solimp=list(PAD_SOLIMP),
                solmix=PAD_SOLMIX,
                group=4,  # not drawn: inside the brick's envelope except a 0.5 mm cap
                rgba=list(params.rgba),
            )
    return body


def tower_poses(
    center_xy_m: np.ndarray, yaw_rad: float, params: list[BrickParams]
) -> list[tuple[np.ndarray, float]]:
    """Brick centre positions and yaws for a tower, layer by layer (alternating 90 degrees).

    Each layer sits on the tallest brick below it plus `LAYER_GAP_M`, so nothing starts in penetration.
    """
    poses = []
    z = 0.0
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    for layer in range(N_LAYERS):
        layer_params = params[layer * BRICKS_PER_LAYER : (layer + 1) * BRICKS_PER_LAYER]
        height = max(p.size_m[2] for p in layer_params)
        z_center = z + LAYER_GAP_M + height / 2
        layer_yaw = yaw_rad + (np.pi / 2 if layer % 2 else 0.0)
        for i, p in enumerate(layer_params):
            offset = (i - 1) * (BRICK_SIZE_M[1] + ACROSS_GAP_M)  # across the long axis
            if layer % 2:  # bricks along world y (in tower frame), offset along tower x
                local = np.array([offset, 0.0])
            else:
                local = np.array([0.0, offset])
            xy = center_xy_m + np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])
            poses.append((np.array([xy[0], xy[1], z_center - 0.0 + (p.size_m[2] - height) / 2]), layer_yaw))
        z = z + LAYER_GAP_M + height
    return poses


def domino_poses(
    start_xy_m: np.ndarray, yaw_rad: float, n: int, spacing_m: float, params: list[BrickParams]
) -> list[tuple[np.ndarray, float]]:
    """Bricks lying flat in a row (for the dominoes task the operator stands them up)."""
    direction = np.array([np.cos(yaw_rad), np.sin(yaw_rad)])
    return [
        (
            np.array([*(start_xy_m + i * spacing_m * direction), params[i].size_m[2] / 2 + LAYER_GAP_M]),
            yaw_rad + np.pi / 2,
        )
        for i in range(n)
    ]


__all__ = [
    "ACROSS_GAP_M",
    "BRICKS_PER_LAYER",
    "BRICK_SIZE_M",
    "HEIGHT_TOLERANCE_M",
    "LAYER_GAP_M",
    "NAIVE_SCALE",
    "N_BRICKS",
    "N_LAYERS",
    "PAD_DAMPRATIO",
    "PAD_PROTRUSION_M",
    "PAD_RADIUS_M",
    "PAD_SOLIMP",
    "PAD_TIMECONST_S",
    "SIZE_TOLERANCE_M",
    "WOOD_COLORS",
    "BrickContacts",
    "BrickParams",
    "add_brick",
    "domino_poses",
    "sample_brick",
    "tower_poses",
]
