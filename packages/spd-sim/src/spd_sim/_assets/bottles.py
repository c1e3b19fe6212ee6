"""Bottles of several shapes, and an open bin to toss them into.

Bottle frame: origin at the centre of the underside, +z up to the cap. A bottle is a body primitive, a
shoulder, a neck cylinder and a cap, all on one free body:
    "round"   cylinder body, spherical shoulder (water bottle)
    "slim"    capsule body (sports bottle)
    "square"  box body, box shoulder (juice carton-like bottle)
    "flask"   short wide cylinder body, capsule shoulder (sauce bottle)

Bin frame: origin at the centre of its floor on the table; a static body of a floor and four walls that never
collide with each other or the table (contype 0).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_sim._assets.bodies import add_free_body, add_static_body, friction, yaw_quat_wxyz
from spd_sim._assets.mass import set_total_mass
from spd_sim._sampling import Sampler

SHAPES = ("round", "slim", "square", "flask")
BOTTLE_COLORS = (
    (0.55, 0.75, 0.90),
    (0.20, 0.60, 0.30),
    (0.85, 0.30, 0.20),
    (0.95, 0.85, 0.30),
    (0.90, 0.90, 0.92),
)
CAP_COLORS = ((0.10, 0.30, 0.80), (0.90, 0.90, 0.90), (0.15, 0.15, 0.15), (0.85, 0.10, 0.10))

BIN_NAME = "bin"
BIN_WALL_M = 0.008
BIN_COLOR = (0.30, 0.32, 0.36, 1.0)

MARK_NAME = "mark"
MARK_RADIUS_M = 0.045
"""The round mark on the table a bottle is stood on (a flat disc, seen but never touched)."""
MARK_COLOR = (0.95, 0.95, 0.95, 1.0)


@dataclasses.dataclass(frozen=True)
class BottleParams:
    """Shape; body radius (half-width for "square") and body height, neck radius and height [m]; mass [kg]
    (partly filled), friction, body and cap rgba."""

    shape: str
    radius_m: float
    body_height_m: float
    neck_radius_m: float
    neck_height_m: float
    mass_kg: float
    friction: float
    rgba: tuple[float, float, float, float]
    cap_rgba: tuple[float, float, float, float]

    @property
    def shoulder_height_m(self) -> float:
        if self.shape == "slim":  # the capsule's own hemisphere is the shoulder
            return 0.0
        return self.radius_m * (0.6 if self.shape != "square" else 0.3)

    @property
    def height_m(self) -> float:
        """Underside to top of the cap."""
        return self.body_height_m + self.shoulder_height_m + self.neck_height_m + 0.012


def sample_bottle(sampler: Sampler, key: str) -> BottleParams:
    shape = sampler.choice(f"{key}/shape", SHAPES)
    if shape == "flask":
        radius = sampler.uniform(f"{key}/radius_m", 0.035, 0.045)
        height = sampler.uniform(f"{key}/body_height_m", 0.07, 0.10)
    else:
        radius = sampler.uniform(f"{key}/radius_m", 0.026, 0.036)
        height = sampler.uniform(f"{key}/body_height_m", 0.10, 0.16)
    neck_r = sampler.uniform(f"{key}/neck_radius_m", 0.011, 0.015)
    neck_h = sampler.uniform(f"{key}/neck_height_m", 0.015, 0.035)
    mass = sampler.uniform(f"{key}/mass_kg", 0.04, 0.25)
    friction = sampler.uniform(f"{key}/friction", 0.4, 0.9)
    color = BOTTLE_COLORS[sampler.integer(f"{key}/color", 0, len(BOTTLE_COLORS))]
    alpha = 0.75 if color == BOTTLE_COLORS[0] else 1.0  # clear plastic
    cap = CAP_COLORS[sampler.integer(f"{key}/cap_color", 0, len(CAP_COLORS))]
    return BottleParams(shape, radius, height, neck_r, neck_h, mass, friction, (*color, alpha), (*cap, 1.0))


def add_bottle(
    spec: mujoco.MjSpec, name: str, params: BottleParams, pos_m: np.ndarray, yaw_rad: float
) -> mujoco.MjsBody:
    """A free bottle standing at `pos_m` (underside centre, world frame), turned `yaw_rad` about z."""
    body = add_free_body(spec, name, pos_m, yaw_quat_wxyz(yaw_rad))
    style = dict(rgba=list(params.rgba), friction=friction(params.friction), condim=4)
    r, h = params.radius_m, params.body_height_m
    sh = params.shoulder_height_m
    geom = mujoco.mjtGeom
    geoms = []
    if params.shape == "round":
        geoms.append(
            body.add_geom(
                name=f"{name}_body", type=geom.mjGEOM_CYLINDER, size=[r, h / 2, 0], pos=[0, 0, h / 2], **style
            )
        )
        geoms.append(
            body.add_geom(
                name=f"{name}_shoulder", type=geom.mjGEOM_ELLIPSOID, size=[r, r, sh], pos=[0, 0, h], **style
            )
        )
    elif params.shape == "slim":
        # A capsule standing on its hemisphere would roll: a flat cylinder foot carries it.
        geoms.append(
            body.add_geom(
                name=f"{name}_foot",
                type=geom.mjGEOM_CYLINDER,
                size=[r * 0.9, 0.004, 0],
                pos=[0, 0, 0.004],
                **style,
            )
        )
        bottom = 0.002  # the lower hemisphere's lowest point, inside the foot
        geoms.append(
            body.add_geom(
                name=f"{name}_body",
                type=geom.mjGEOM_CAPSULE,
                size=[r, (h - bottom) / 2 - r, 0],
                pos=[0, 0, (bottom + h) / 2],
                **style,
            )
        )
    elif params.shape == "square":
        geoms.append(
            body.add_geom(
                name=f"{name}_body", type=geom.mjGEOM_BOX, size=[r, r, h / 2], pos=[0, 0, h / 2], **style
            )
        )
        geoms.append(
            body.add_geom(
                name=f"{name}_shoulder",
                type=geom.mjGEOM_BOX,
                size=[r * 0.6, r * 0.6, sh / 2],
                pos=[0, 0, h + sh / 2],
                **style,
            )
        )
    else:  # flask
        geoms.append(
            body.add_geom(
                name=f"{name}_body", type=geom.mjGEOM_CYLINDER, size=[r, h / 2, 0], pos=[0, 0, h / 2], **style
            )
        )
        geoms.append(
            body.add_geom(
                name=f"{name}_shoulder",
                type=geom.mjGEOM_CAPSULE,
                size=[r * 0.6, sh / 2, 0],
                pos=[0, 0, h + sh / 2],
                **style,
            )
        )
    neck_z0 = h - 0.005 if params.shape == "slim" else h + sh * 0.8  # the neck starts inside the shoulder
    geoms.append(
        body.add_geom(
            name=f"{name}_neck",
            type=geom.mjGEOM_CYLINDER,
            size=[params.neck_radius_m, params.neck_height_m / 2, 0],
            pos=[0, 0, neck_z0 + params.neck_height_m / 2],
            **style,
        )
    )
    cap_style = dict(style, rgba=list(params.cap_rgba))
    geoms.append(
        body.add_geom(
            name=f"{name}_cap",
            type=geom.mjGEOM_CYLINDER,
            size=[params.neck_radius_m + 0.0015, 0.006, 0],
            pos=[0, 0, neck_z0 + params.neck_height_m + 0.006],
            **cap_style,
        )
    )
    set_total_mass(geoms, params.mass_kg)
    return body


@dataclasses.dataclass(frozen=True)
class BinParams:
    """Inner half-extents in x and y, wall height [m]."""

    inner_half_x_m: float
    inner_half_y_m: float
    wall_height_m: float


def sample_bin(sampler: Sampler) -> BinParams:
    return BinParams(
        inner_half_x_m=sampler.uniform("bin/inner_half_x_m", 0.09, 0.12),
        inner_half_y_m=sampler.uniform("bin/inner_half_y_m", 0.10, 0.14),
        wall_height_m=sampler.uniform("bin/wall_height_m", 0.10, 0.16),
    )


def add_bin(spec: mujoco.MjSpec, params: BinParams, pos_m: np.ndarray, yaw_rad: float) -> mujoco.MjsBody:
    body = add_static_body(spec, BIN_NAME, pos_m, yaw_rad)
    style = dict(type=mujoco.mjtGeom.mjGEOM_BOX, rgba=list(BIN_COLOR), contype=0, conaffinity=1)
    ax, ay, h, w = params.inner_half_x_m, params.inner_half_y_m, params.wall_height_m, BIN_WALL_M
    body.add_geom(name=f"{BIN_NAME}_floor", size=[ax + w, ay + w, w / 2], pos=[0, 0, w / 2], **style)
    for sign in (-1, 1):
        tag = "+" if sign > 0 else "-"
        body.add_geom(
            name=f"{BIN_NAME}_wall_x{tag}",
            size=[w / 2, ay + w, h / 2],
            pos=[sign * (ax + w / 2), 0, h / 2],
            **style,
        )
        body.add_geom(
            name=f"{BIN_NAME}_wall_y{tag}",
            size=[ax, w / 2, h / 2],
            pos=[0, sign * (ay + w / 2), h / 2],
            **style,
        )
    return body


def add_mark(spec: mujoco.MjSpec, pos_m: np.ndarray) -> mujoco.MjsBody:
    """The static mark `MARK_NAME`: a 1 mm disc of radius `MARK_RADIUS_M` on the table at `pos_m` (world,
    its centre on the table top); visual only (contype and conaffinity 0), so a bottle stands on the table."""
    body = add_static_body(spec, MARK_NAME, pos_m, 0.0)
    body.add_geom(
        name=f"{MARK_NAME}_disc",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[MARK_RADIUS_M, 0.0005, 0.0],
        pos=[0.0, 0.0, 0.0005],
        rgba=list(MARK_COLOR),
        contype=0,
        conaffinity=0,
    )
    return body


__all__ = [
    "BIN_COLOR",
    "BIN_NAME",
    "BIN_WALL_M",
    "BOTTLE_COLORS",
    "CAP_COLORS",
    "MARK_COLOR",
    "MARK_NAME",
    "MARK_RADIUS_M",
    "SHAPES",
    "BinParams",
    "BottleParams",
    "add_bin",
    "add_bottle",
    "add_mark",
    "sample_bin",
    "sample_bottle",
]
