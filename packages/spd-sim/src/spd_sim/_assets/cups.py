"""Stacking cups: six identical open-top tapered cups that nest inside each other and stack upside down.

Cup frame: origin at the centre of the underside, +z up through the opening. Geometry of one cup:
- bottom: a flat cylinder of radius `bottom_radius_m`;
- wall: `WALL_SEGMENTS` thin boxes on a cone (mid-surface radius grows with `slope` per metre of height),
  each as wide as the cone's polygon side at the bottom, so neighbours meet there and leave narrow slits
  towards the rim (narrower than a fingertip);
- lip: a ring of `WALL_SEGMENTS` capsules around the rim, its inner side flush with the wall's inner side;
- nubs: `N_NUBS` small spheres on the outside of the wall, `nub_drop_m` below the rim. In a nest the inner
  cup's nubs sit on the outer cup's lip: that fixes the nesting pitch (`nest_pitch_m`) and keeps the walls
  of nested cups apart by `nest_gap_m` (> 0 for every sampled cup, checked by `CupParams.nest_gap_m`), so a
  nest rests on 4 sphere-capsule contacts instead of two cones rubbing.
Walls of different cups do not collide with each other (`WALL_CONTYPE`).

Wall contacts are stiff (`CONTACT_TIMECONST_S`, the wall's solref winning over the robot's, the table's and
another cup's part by `CONTACT_SOLMIX`): with MuJoCo's default time constant (0.02 s) a fist squeezing a
nest pushed fingers through the 1.8 mm walls into the cups inside, each wall crossed adding contacts (`spd
bench sim`'s crush: 72-103 contacts on average on seeds 0-1, 1.3-1.8x real time); with stiff walls the
fingers stop at the outer wall (34-46 contacts on seeds 0-3). Stiffening every cup geom cut contacts further
(25-30) but lowered the scripted pyramid's scores (mean 4.8 of 8 against 5.8 on seeds 0-4; walls only: 5.2,
all 5 successes either way). Letting lips skip walls would cut contacts too, but then a misplaced upper
cup's lip sinks through the wall below instead of sliding off it.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_sim._assets.bodies import add_free_body, friction, yaw_quat_wxyz
from spd_sim._assets.mass import set_total_mass
from spd_sim._assets.segments import add_box_ring, add_capsule_between
from spd_sim._sampling import Sampler

N_CUPS = 6
WALL_SEGMENTS = 12
N_NUBS = 4
WALL_M = 0.0018
LIP_RADIUS_M = 0.0025
NUB_RADIUS_M = 0.0035
BOTTOM_M = 0.003
CUP_COLORS = (
    (0.85, 0.15, 0.15),
    (0.15, 0.45, 0.85),
    (0.15, 0.65, 0.30),
    (0.95, 0.65, 0.10),
    (0.55, 0.25, 0.70),
)
WALL_CONTYPE = 2
"""Walls collide with everything of contype 1 (robot, table, other cups' bottoms, lips and nubs) but not with
each other: two thin box walls produce up to 8 contacts per pair, and a squeezed nest or heap had 100+ of
them. Lips, nubs and bottoms still keep cups from passing through each other's walls."""
CONTACT_TIMECONST_S = 0.005
"""solref time constant of the cup walls' contacts [s] (2.4 timesteps at 480 Hz; MuJoCo's default is 0.02)."""
CONTACT_DAMPRATIO = 1.0
CONTACT_SOLMIX = 100.0
"""A wall's solref wins when mixed with another geom's default one (MuJoCo weighs solref by solmix)."""
_NUB_INSET = 0.3
"""Nub centre inward of the lip's crest, in lip radii: the nest self-centres on the lip's inner shoulder."""


@dataclasses.dataclass(frozen=True)
class CupParams:
    """One cup (all six of a set share it): bottom radius, height [m], wall slope [m/m], mass [kg],
    friction, rgba."""

    bottom_radius_m: float
    height_m: float
    slope: float
    mass_kg: float
    friction: float
    rgba: tuple[float, float, float, float]

    def wall_radius_m(self, z_m: float) -> float:
        """Mid-surface radius of the wall at height `z_m` (cup frame)."""
        return self.bottom_radius_m + self.slope * z_m

    @property
    def top_radius_m(self) -> float:
        return self.wall_radius_m(self.height_m)

    @property
    def lip_ring_radius_m(self) -> float:
        """Radius of the lip capsules' centreline at the middle of each capsule (inner side flush with the
        wall's inner face there)."""
        return self.top_radius_m - WALL_M / 2 + LIP_RADIUS_M

    @property
    def nub_drop_m(self) -> float:
        """How far below the rim the nubs' centres are: as low as keeps them touching the wall."""
        # Nub centre radius = lip radius - inset; its distance out of the wall's outer face must stay below
        # 80 % of its radius: lip - inset - (wall(h - drop) + wall/2) < 0.8 nub.
        excess = LIP_RADIUS_M * (1 - _NUB_INSET) - WALL_M
        return (0.8 * NUB_RADIUS_M - excess) / self.slope

    @property
    def nub_radius_pos_m(self) -> float:
        return self.lip_ring_radius_m - _NUB_INSET * LIP_RADIUS_M

    @property
    def nest_pitch_m(self) -> float:
        """Height of a nested cup's origin above the cup it sits in."""
        dz = np.sqrt((NUB_RADIUS_M + LIP_RADIUS_M) ** 2 - (_NUB_INSET * LIP_RADIUS_M) ** 2)
        return self.nub_drop_m + dz  # nub centre (h - drop) + pitch = lip height h + dz

    @property
    def nest_gap_m(self) -> float:
        """Radial clearance between the walls of two nested cups, worst case over their relative yaw (the
        corners of one polygonal wall against the faces of the other)."""
        half_w = self.bottom_radius_m * np.tan(np.pi / WALL_SEGMENTS)
        r_out = self.top_radius_m + WALL_M / 2
        corner_excess = np.hypot(r_out, half_w) - r_out
        return self.slope * self.nest_pitch_m - WALL_M - corner_excess

    @property
    def inverted_height_m(self) -> float:
        """Height of the cup's origin above a flat support when it stands upside down on its lip."""
        return self.height_m + LIP_RADIUS_M


def sample_cup_set(sampler: Sampler, key: str) -> CupParams:
    """Speed-stacking cups: bottom 30-34 mm radius, 85-100 mm tall, wall slope 0.11-0.15, 15-30 g."""
    return CupParams(
        bottom_radius_m=sampler.uniform(f"{key}/bottom_radius_m", 0.030, 0.034),
        height_m=sampler.uniform(f"{key}/height_m", 0.085, 0.100),
        slope=sampler.uniform(f"{key}/slope", 0.11, 0.15),
        mass_kg=sampler.uniform(f"{key}/mass_kg", 0.015, 0.030),
        friction=sampler.uniform(f"{key}/friction", 0.4, 0.8),
        rgba=(*CUP_COLORS[sampler.integer(f"{key}/color", 0, len(CUP_COLORS))], 1.0),
    )


def add_cup(
    spec: mujoco.MjSpec, name: str, params: CupParams, pos_m: np.ndarray, quat_wxyz: np.ndarray
) -> mujoco.MjsBody:
    """A free cup body with its frame at `pos_m` / `quat_wxyz` (world)."""
    body = add_free_body(spec, name, pos_m, quat_wxyz)
    # condim 3: light plastic cups need no torsional friction, and a pyramid has ~100 contacts.
    style = dict(rgba=list(params.rgba), friction=friction(params.friction), condim=3)
    stiff = dict(solref=[CONTACT_TIMECONST_S, CONTACT_DAMPRATIO], solmix=CONTACT_SOLMIX)
    h = params.height_m
    geoms = [
        body.add_geom(
            name=f"{name}_bottom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[params.bottom_radius_m + WALL_M / 2, BOTTOM_M / 2, 0.0],
            pos=[0.0, 0.0, BOTTOM_M / 2],
            **style,
        )
    ]
    z0 = BOTTOM_M / 2
    tilt = np.arctan(params.slope)
    length = (h - z0) / np.cos(tilt)
    r_c = params.wall_radius_m((z0 + h) / 2)
    width = 2 * params.wall_radius_m(z0) * np.tan(np.pi / WALL_SEGMENTS)
    geoms += add_box_ring(
        body,
        f"{name}_wall",
        WALL_SEGMENTS,
        r_c,
        (z0 + h) / 2,
        [WALL_M / 2, width / 2, length / 2],
        tilt,
        contype=WALL_CONTYPE,
        conaffinity=1,
        **style,
        **stiff,
    )
    # Lip: capsule k spans the face of wall segment k; its ends are the polygon's corners.
    rho_v = params.lip_ring_radius_m / np.cos(np.pi / WALL_SEGMENTS)
    for k in range(WALL_SEGMENTS):
        a0, a1 = 2 * np.pi * (k - 0.5) / WALL_SEGMENTS, 2 * np.pi * (k + 0.5) / WALL_SEGMENTS
        p0 = np.array([rho_v * np.cos(a0), rho_v * np.sin(a0), h])
        p1 = np.array([rho_v * np.cos(a1), rho_v * np.sin(a1), h])
        geoms.append(add_capsule_between(body, f"{name}_lip_{k:02d}", p0, p1, LIP_RADIUS_M, **style))
    z_nub = h - params.nub_drop_m
    for k in range(N_NUBS):
        phi = 2 * np.pi * k / N_NUBS  # on wall faces (k * 3 of 12), not seams
        geoms.append(
            body.add_geom(
                name=f"{name}_nub_{k}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[NUB_RADIUS_M, 0.0, 0.0],
                pos=[params.nub_radius_pos_m * np.cos(phi), params.nub_radius_pos_m * np.sin(phi), z_nub],
                **style,
            )
        )
    set_total_mass(geoms, params.mass_kg)
    return body


UPRIGHT_QUAT = np.array([1.0, 0.0, 0.0, 0.0])
INVERTED_QUAT = np.array([0.0, 1.0, 0.0, 0.0])
"""Upside down: 180 degrees about x."""


def yawed(quat_wxyz: np.ndarray, yaw_rad: float) -> np.ndarray:
    """`quat_wxyz` preceded by a world yaw."""
    qz = np.array(yaw_quat_wxyz(yaw_rad))
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, np.asarray(quat_wxyz, dtype=np.float64))
    return out


def pyramid_positions_m(
    params: CupParams, center_xy_m: np.ndarray, yaw_rad: float, rows: tuple[int, ...] = (3, 2, 1)
) -> list[np.ndarray]:
    """Origins of inverted cups in a pyramid (bottom row first) along the direction `yaw_rad`: cups of a row
    1 mm apart at the lip, each upper cup centred over two lower ones."""
    pitch = 2 * (params.lip_ring_radius_m / np.cos(np.pi / WALL_SEGMENTS) + LIP_RADIUS_M) + 1e-3
    direction = np.array([np.cos(yaw_rad), np.sin(yaw_rad)])
    out = []
    for level, n in enumerate(rows):
        z = (level + 1) * params.inverted_height_m + level * 2e-4 + 1e-4
        for i in range(n):
            offset = (i - (n - 1) / 2) * pitch
            out.append(np.array([*(center_xy_m + offset * direction), z]))
    return out
