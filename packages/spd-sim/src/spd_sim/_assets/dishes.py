"""Dishes: round plates of several sizes and a dish rack with upright slots.

Plate frame: origin at the centre of the plate's underside, +z along the plate's normal (up when it lies
flat). A plate is a flat cylinder (the well) and a ring of `RIM_SEGMENTS` thin boxes tilted up by the rim
angle (the rim), all on one free body.

Rack frame: origin at the centre of the rack's base on the table, slots along +y; a plate stands in a slot
with its normal along the rack's y axis. The rack is one static body (floor rails + two rows of capsule
pins); its parts never collide with each other or the table (contype 0), while plates and fingers hit them.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_sim._assets.bodies import add_free_body, add_static_body, friction
from spd_sim._assets.mass import set_total_mass
from spd_sim._assets.segments import add_box_ring
from spd_sim._sampling import Sampler

RIM_SEGMENTS = 12
PLATE_RADIUS_RANGE_M = (0.080, 0.115)
"""Side plates (16 cm) to dinner plates (23 cm)."""
PLATE_COLORS = (
    (0.95, 0.95, 0.92),
    (0.85, 0.90, 0.95),
    (0.93, 0.86, 0.78),
    (0.70, 0.80, 0.72),
    (0.90, 0.75, 0.72),
)

RACK_NAME = "dish_rack"
RACK_SLOT_PITCH_M = 0.040
RACK_PIN_RADIUS_M = 0.004
RACK_PIN_HEIGHT_M = 0.075
RACK_ROW_OFFSET_M = 0.045
"""Pin rows at rack x = +-RACK_ROW_OFFSET_M; a standing plate passes between them."""
RACK_BASE_HEIGHT_M = 0.012
RACK_COLOR = (0.75, 0.76, 0.78, 1.0)


@dataclasses.dataclass(frozen=True)
class PlateParams:
    """One plate: outer radius, well radius, wall thickness [m], rim angle [rad], mass [kg], friction, rgba."""

    radius_m: float
    well_radius_m: float
    thickness_m: float
    rim_angle_rad: float
    mass_kg: float
    friction: float
    rgba: tuple[float, float, float, float]

    @property
    def rim_rise_m(self) -> float:
        """Height of the rim's outer edge above the well's top face."""
        return (self.radius_m - self.well_radius_m) * np.tan(self.rim_angle_rad)

    @property
    def depth_m(self) -> float:
        """Overall height of the plate lying flat (underside to the rim's top edge)."""
        return self.thickness_m + self.rim_rise_m + self.thickness_m * np.cos(self.rim_angle_rad) / 2


def sample_plate(sampler: Sampler, key: str, radius_m: float | None = None) -> PlateParams:
    """Radius drawn unless given; proportions, stoneware areal density (9-14 kg/m^2), friction, colour."""
    r = sampler.uniform(f"{key}/radius_m", *PLATE_RADIUS_RANGE_M) if radius_m is None else radius_m
    well = r * sampler.uniform(f"{key}/well_fraction", 0.55, 0.7)
    thickness = sampler.uniform(f"{key}/thickness_m", 0.004, 0.006)
    angle = sampler.uniform(f"{key}/rim_angle_rad", 0.15, 0.35)
    mass = sampler.uniform(f"{key}/areal_density_kg_m2", 9.0, 14.0) * np.pi * r**2
    friction = sampler.uniform(f"{key}/friction", 0.4, 0.8)
    color = PLATE_COLORS[sampler.integer(f"{key}/color", 0, len(PLATE_COLORS))]
    return PlateParams(r, well, thickness, angle, float(mass), friction, (*color, 1.0))


def add_plate(
    spec: mujoco.MjSpec, name: str, params: PlateParams, pos_m: np.ndarray, quat_wxyz: np.ndarray
) -> mujoco.MjsBody:
    """A free plate body with its frame at `pos_m` / `quat_wxyz` (world)."""
    body = add_free_body(spec, name, pos_m, quat_wxyz)
    t = params.thickness_m
    style = dict(rgba=list(params.rgba), friction=friction(params.friction), condim=4)
    geoms = [
        body.add_geom(
            name=f"{name}_well",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[params.well_radius_m, t / 2, 0.0],
            pos=[0.0, 0.0, t / 2],
            **style,
        )
    ]
    a = params.rim_angle_rad
    span = params.radius_m - params.well_radius_m
    length = span / np.cos(a) + t * np.tan(a)  # reaches into the well so the joint has no gap
    r_mid = params.well_radius_m + span / 2
    width = 2 * params.radius_m * np.tan(np.pi / RIM_SEGMENTS)
    z_mid = t / 2 + (span / 2) * np.tan(a)
    geoms += add_box_ring(
        body, f"{name}_rim", RIM_SEGMENTS, r_mid, z_mid, [length / 2, width / 2, t / 2], -a, **style
    )
    set_total_mass(geoms, params.mass_kg)
    return body


@dataclasses.dataclass(frozen=True)
class RackParams:
    """Rack: number of slots, colour. Slot pitch and pin sizes are fixed (`RACK_*`)."""

    n_slots: int = 6

    @property
    def length_m(self) -> float:
        return (self.n_slots + 1) * RACK_SLOT_PITCH_M


def slot_y_m(rack: RackParams, slot: int) -> float:
    """Centre of slot `slot` along the rack's y axis (rack frame)."""
    return (slot - (rack.n_slots - 1) / 2) * RACK_SLOT_PITCH_M


def add_rack(spec: mujoco.MjSpec, rack: RackParams, pos_m: np.ndarray, yaw_rad: float) -> mujoco.MjsBody:
    """The static dish rack: two base rails, and a pin between every two slots in each of two rows."""
    body = add_static_body(spec, RACK_NAME, pos_m, yaw_rad)
    style = dict(rgba=list(RACK_COLOR), contype=0, conaffinity=1, friction=friction(0.6))
    half_len = rack.length_m / 2
    # Floor: a plate between the pin rows on which standing plates rest, and two rails under the pins.
    body.add_geom(
        name=f"{RACK_NAME}_floor",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[RACK_ROW_OFFSET_M + 0.012, half_len, RACK_BASE_HEIGHT_M / 2],
        pos=[0.0, 0.0, RACK_BASE_HEIGHT_M / 2],
        **style,
    )
    z0 = RACK_BASE_HEIGHT_M
    for row, x in enumerate((-RACK_ROW_OFFSET_M, RACK_ROW_OFFSET_M)):
        for k in range(rack.n_slots + 1):
            y = (k - rack.n_slots / 2) * RACK_SLOT_PITCH_M
            body.add_geom(
                name=f"{RACK_NAME}_pin_{row}_{k:02d}",
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                size=[RACK_PIN_RADIUS_M, RACK_PIN_HEIGHT_M / 2, 0.0],
                pos=[x, y, z0 + RACK_PIN_HEIGHT_M / 2],
                **style,
            )
    return body


def racked_plate_pose(
    rack: RackParams, rack_pos_m: np.ndarray, rack_yaw_rad: float, slot: int, plate: PlateParams
) -> tuple[np.ndarray, np.ndarray]:
    """World pose (pos, quat wxyz) of `plate` standing in `slot`, its underside towards the rack's -y, lifted
    1 mm clear of the floor and centred in the slot."""
    c, s = np.cos(rack_yaw_rad), np.sin(rack_yaw_rad)
    y_local = slot_y_m(rack, slot) - plate.depth_m / 2
    x_local = 0.0
    z = RACK_BASE_HEIGHT_M + plate.radius_m + plate.thickness_m + 1e-3
    pos = np.array([rack_pos_m[0] + c * x_local - s * y_local, rack_pos_m[1] + s * x_local + c * y_local, z])
    # Plate +z onto rack +y: rotate -90 degrees about the rack's x axis, after the rack's yaw.
    qz = np.array([np.cos(rack_yaw_rad / 2), 0.0, 0.0, np.sin(rack_yaw_rad / 2)])
    qx = np.array([np.cos(-np.pi / 4), np.sin(-np.pi / 4), 0.0, 0.0])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, qz, qx)
    return pos, quat
