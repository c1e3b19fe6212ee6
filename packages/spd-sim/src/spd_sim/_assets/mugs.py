"""Mugs with handles, and a mug tree with hooks to hang them on.

Mug frame: origin at the centre of the underside, +z up through the opening, the handle on the +x side in
the x-z plane. The wall is a ring of `WALL_SEGMENTS` upright boxes over a flat cylinder bottom; the handle is
a chain of capsules (a ring open towards the wall) whose inside leaves room for a hook.

Tree frame: origin at the centre of the base on the table, +z up the pole. Hooks are capsules rising
`HOOK_PITCH_RAD` from horizontal, so a hung handle slides towards the pole and stays. The tree is one static
body whose parts never collide with each other or the table (contype 0).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_sim._assets.bodies import add_free_body, add_static_body, friction, yaw_quat_wxyz
from spd_sim._assets.mass import set_total_mass
from spd_sim._assets.segments import add_capsule_between
from spd_sim._sampling import Sampler

WALL_SEGMENTS = 12
HANDLE_SHAPES = ("round", "oval", "square", "d")
MUG_COLORS = (
    (0.95, 0.95, 0.93),
    (0.80, 0.15, 0.15),
    (0.15, 0.35, 0.70),
    (0.20, 0.55, 0.35),
    (0.95, 0.75, 0.20),
    (0.25, 0.25, 0.28),
)

TREE_NAME = "mug_tree"
HOOK_PITCH_RAD = 0.45
HOOK_LENGTH_M = 0.075
HOOK_RADIUS_M = 0.0045
POLE_RADIUS_M = 0.012
POLE_HEIGHT_M = 0.32
TREE_COLOR = (0.55, 0.38, 0.22, 1.0)
HOOKS: tuple[tuple[float, float], ...] = (
    (np.pi - 0.5, 0.22),
    (np.pi + 0.5, 0.22),
    (np.pi / 2, 0.27),
    (-np.pi / 2, 0.27),
)
"""(yaw [rad] in the tree frame, height [m] of the hook's root on the pole); tree -x faces the robot."""


@dataclasses.dataclass(frozen=True)
class MugParams:
    """Outer radius, height, wall thickness [m]; handle shape, reach and half-height of its inside [m],
    handle bar radius [m]; mass [kg]; friction; rgba."""

    radius_m: float
    height_m: float
    wall_m: float
    handle_shape: str
    handle_reach_m: float
    handle_half_height_m: float
    handle_bar_m: float
    mass_kg: float
    friction: float
    rgba: tuple[float, float, float, float]


def sample_mug(sampler: Sampler, key: str) -> MugParams:
    """Body 70-90 mm across, 80-105 mm tall; handle inside at least 22 mm deep and 44 mm tall (a hook fits)."""
    radius = sampler.uniform(f"{key}/radius_m", 0.035, 0.045)
    height = sampler.uniform(f"{key}/height_m", 0.080, 0.105)
    shape = sampler.choice(f"{key}/handle_shape", HANDLE_SHAPES)
    reach = sampler.uniform(f"{key}/handle_reach_m", 0.024, 0.032)
    half_h = sampler.uniform(f"{key}/handle_half_height_fraction", 0.26, 0.34) * height
    bar = sampler.uniform(f"{key}/handle_bar_m", 0.004, 0.006)
    mass = sampler.uniform(f"{key}/mass_kg", 0.22, 0.38)
    friction = sampler.uniform(f"{key}/friction", 0.5, 0.9)
    color = MUG_COLORS[sampler.integer(f"{key}/color", 0, len(MUG_COLORS))]
    return MugParams(radius, height, 0.004, shape, reach, half_h, bar, mass, friction, (*color, 1.0))


def handle_points_m(params: MugParams) -> np.ndarray:
    """(n, 3) centreline of the handle in the mug frame (x-z plane), bottom attachment to top attachment."""
    x0 = params.radius_m - params.wall_m / 2  # starts inside the wall so the joint is closed
    zc = 0.55 * params.height_m
    a = params.handle_reach_m + params.handle_bar_m + params.wall_m / 2
    b = params.handle_half_height_m + params.handle_bar_m
    if params.handle_shape in ("round", "oval"):
        theta = np.linspace(-np.pi / 2, np.pi / 2, 7)
        aa = a if params.handle_shape == "oval" else max(a, b * 0.8)
        pts = [(x0 + aa * np.cos(t), 0.0, zc + b * np.sin(t)) for t in theta]
    elif params.handle_shape == "square":
        pts = [(x0, 0.0, zc - b), (x0 + a, 0.0, zc - b), (x0 + a, 0.0, zc + b), (x0, 0.0, zc + b)]
    else:  # "d": flat top bar, round lower half
        theta = np.linspace(-np.pi / 2, 0.0, 4)
        pts = [(x0 + a * np.cos(t), 0.0, zc + b * np.sin(t)) for t in theta] + [
            (x0 + a, 0.0, zc + b),
            (x0, 0.0, zc + b),
        ]
    return np.array(pts)


def add_mug(
    spec: mujoco.MjSpec, name: str, params: MugParams, pos_m: np.ndarray, yaw_rad: float
) -> mujoco.MjsBody:
    """A free mug body standing at `pos_m` (underside centre, world), its handle towards world yaw `yaw_rad`."""
    body = add_free_body(spec, name, pos_m, yaw_quat_wxyz(yaw_rad))
    style = dict(rgba=list(params.rgba), friction=friction(params.friction), condim=4)
    bottom_m = 0.006
    geoms = [
        body.add_geom(
            name=f"{name}_bottom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[params.radius_m, bottom_m / 2, 0.0],
            pos=[0.0, 0.0, bottom_m / 2],
            **style,
        )
    ]
    r_mid = params.radius_m - params.wall_m / 2
    width = 2 * params.radius_m * np.tan(np.pi / WALL_SEGMENTS)
    wall_h = params.height_m - bottom_m / 2  # from the middle of the bottom (never touches the table)
    for k in range(WALL_SEGMENTS):
        phi = 2 * np.pi * (k + 0.5) / WALL_SEGMENTS  # a seam, not a face, at the handle
        geoms.append(
            body.add_geom(
                name=f"{name}_wall_{k:02d}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[params.wall_m / 2, width / 2, wall_h / 2],
                pos=[r_mid * np.cos(phi), r_mid * np.sin(phi), bottom_m / 2 + wall_h / 2],
                quat=[np.cos(phi / 2), 0.0, 0.0, np.sin(phi / 2)],
                **style,
            )
        )
    pts = handle_points_m(params)
    for k in range(len(pts) - 1):
        geoms.append(
            add_capsule_between(body, f"{name}_handle_{k}", pts[k], pts[k + 1], params.handle_bar_m, **style)
        )
    set_total_mass(geoms, params.mass_kg)
    return body


def hook_segment_m(yaw_rad: float, root_height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Root and tip of a hook's centreline in the tree frame."""
    direction = np.array(
        [
            np.cos(yaw_rad) * np.cos(HOOK_PITCH_RAD),
            np.sin(yaw_rad) * np.cos(HOOK_PITCH_RAD),
            np.sin(HOOK_PITCH_RAD),
        ]
    )
    root = np.array([0.0, 0.0, root_height_m]) + direction * (POLE_RADIUS_M * 0.5)
    return root, root + direction * HOOK_LENGTH_M


def add_mug_tree(spec: mujoco.MjSpec, pos_m: np.ndarray, yaw_rad: float) -> mujoco.MjsBody:
    """The static mug tree: a weighted base disc, a pole and the `HOOKS`, named `mug_tree_hook_<i>`."""
    body = add_static_body(spec, TREE_NAME, pos_m, yaw_rad)
    style = dict(rgba=list(TREE_COLOR), contype=0, conaffinity=1, friction=friction(0.5))
    body.add_geom(
        name=f"{TREE_NAME}_base",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.075, 0.008, 0.0],
        pos=[0, 0, 0.008],
        **style,
    )
    body.add_geom(
        name=f"{TREE_NAME}_pole",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[POLE_RADIUS_M, POLE_HEIGHT_M / 2, 0.0],
        pos=[0, 0, POLE_HEIGHT_M / 2],
        **style,
    )
    for i, (yaw, height) in enumerate(HOOKS):
        root, tip = hook_segment_m(yaw, height)
        add_capsule_between(body, f"{TREE_NAME}_hook_{i}", root, tip, HOOK_RADIUS_M, **style)
    return body


def hook_geom_names() -> list[str]:
    return [f"{TREE_NAME}_hook_{i}" for i in range(len(HOOKS))]


def hanging_pose(
    tree_pos_m: np.ndarray, tree_xmat: np.ndarray, hook: int, params: MugParams, clearance_m: float = 0.002
) -> tuple[np.ndarray, np.ndarray]:
    """World pose (pos, quat wxyz) of a mug hung on hook `hook` of a tree at `tree_pos_m` / `tree_xmat`
    (3x3 or 9 values): the hook runs through the handle along the mug's y axis, 70 % out along its length,
    with the handle's top bar `clearance_m` above it. Used to script hung states (tests, demos)."""
    R_wt = np.asarray(tree_xmat, dtype=np.float64).reshape(3, 3)
    root, tip = hook_segment_m(*HOOKS[hook])
    point_w = np.asarray(tree_pos_m) + R_wt @ (root + 0.7 * (tip - root))
    y = R_wt @ (tip - root)
    y /= np.linalg.norm(y)
    z = np.array([0.0, 0.0, 1.0]) - y[2] * y
    z /= np.linalg.norm(z)
    R_wm = np.stack([np.cross(y, z), y, z], axis=1)
    pts = handle_points_m(params)
    x_mid = (pts[:, 0].min() + pts[:, 0].max()) / 2
    under_bar = np.array([x_mid, 0.0, pts[:, 2].max() - params.handle_bar_m - HOOK_RADIUS_M - clearance_m])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R_wm.flatten())
    return point_w - R_wm @ under_bar, quat


__all__ = [
    "HANDLE_SHAPES",
    "HOOKS",
    "HOOK_LENGTH_M",
    "HOOK_PITCH_RAD",
    "HOOK_RADIUS_M",
    "MUG_COLORS",
    "POLE_HEIGHT_M",
    "POLE_RADIUS_M",
    "TREE_COLOR",
    "TREE_NAME",
    "WALL_SEGMENTS",
    "MugParams",
    "add_mug",
    "add_mug_tree",
    "handle_points_m",
    "hanging_pose",
    "hook_geom_names",
    "hook_segment_m",
    "sample_mug",
]
