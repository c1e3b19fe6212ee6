"""Jenga bricks: a standard 54-brick tower (18 layers of 3) and other layouts of the same bricks.

Brick nominal size 75 x 25 x 15 mm (length x width x height), beech wood about 650 kg/m^3 (~18 g).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_sim._sampling import Sampler

BRICK_SIZE_M = (0.075, 0.025, 0.015)
N_LAYERS = 18
BRICKS_PER_LAYER = 3
N_BRICKS = N_LAYERS * BRICKS_PER_LAYER  # 54
WOOD_COLORS = ((0.87, 0.72, 0.53), (0.80, 0.64, 0.45), (0.91, 0.78, 0.60), (0.76, 0.60, 0.42))


@dataclasses.dataclass(frozen=True)
class BrickParams:
    """Per-brick physical parameters; sizes in metres (full extents), mass in kg."""

    size_m: tuple[float, float, float]
    mass_kg: float
    friction: float
    rgba: tuple[float, float, float, float]


def sample_brick(sampler: Sampler, key: str, shared_friction: float) -> BrickParams:
    """Manufacturing tolerance +-0.4 mm per side, +-10% mass, friction around the tower's shared value."""
    tol = sampler.uniform_vec(f"{key}/size_tol_m", [-4e-4] * 3, [4e-4] * 3)
    size = tuple(float(s + t) for s, t in zip(BRICK_SIZE_M, tol, strict=True))
    volume = size[0] * size[1] * size[2]
    mass = sampler.uniform(f"{key}/density_kg_m3", 590.0, 710.0) * volume
    friction = shared_friction * sampler.uniform(f"{key}/friction_scale", 0.9, 1.1)
    color = WOOD_COLORS[sampler.integer(f"{key}/color", 0, len(WOOD_COLORS))]
    return BrickParams(size_m=size, mass_kg=mass, friction=friction, rgba=(*color, 1.0))


def add_brick(
    spec: mujoco.MjSpec, name: str, params: BrickParams, pos_m: np.ndarray, yaw_rad: float
) -> mujoco.MjsBody:
    """A free brick body lying flat (long axis along its local x), rotated by `yaw_rad` about world z."""
    body = spec.worldbody.add_body(
        name=name, pos=list(pos_m), quat=[np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)]
    )
    body.add_freejoint(name=f"{name}_free")
    half = [s / 2 for s in params.size_m]
    body.add_geom(
        name=f"{name}_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=half,
        mass=params.mass_kg,
        rgba=list(params.rgba),
        friction=[params.friction, 0.005, 0.0001],
        condim=3,  # sliding friction only: torsional friction (condim 4) adds a row per contact (~1.4x slower
        # on the tower's ~600 contacts) and wooden bricks pivot freely enough without it
    )
    return body


def tower_poses(
    center_xy_m: np.ndarray, yaw_rad: float, params: list[BrickParams]
) -> list[tuple[np.ndarray, float]]:
    """Brick centre positions and yaws for a tower, layer by layer (alternating 90 degrees).

    Each layer sits on the tallest brick below it plus a 0.1 mm gap, so nothing starts in penetration.
    """
    poses = []
    z = 0.0
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    for layer in range(N_LAYERS):
        layer_params = params[layer * BRICKS_PER_LAYER : (layer + 1) * BRICKS_PER_LAYER]
        height = max(p.size_m[2] for p in layer_params)
        z_center = z + 1e-4 + height / 2
        layer_yaw = yaw_rad + (np.pi / 2 if layer % 2 else 0.0)
        for i, p in enumerate(layer_params):
            offset = (i - 1) * (BRICK_SIZE_M[1] + 5e-4)  # across the long axis, 0.5 mm apart
            if layer % 2:  # bricks along world y (in tower frame), offset along tower x
                local = np.array([offset, 0.0])
            else:
                local = np.array([0.0, offset])
            xy = center_xy_m + np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])
            poses.append((np.array([xy[0], xy[1], z_center - 0.0 + (p.size_m[2] - height) / 2]), layer_yaw))
        z = z + 1e-4 + height
    return poses


def domino_poses(
    start_xy_m: np.ndarray, yaw_rad: float, n: int, spacing_m: float, params: list[BrickParams]
) -> list[tuple[np.ndarray, float]]:
    """Bricks lying flat in a row (for the dominoes task the operator stands them up)."""
    direction = np.array([np.cos(yaw_rad), np.sin(yaw_rad)])
    return [
        (
            np.array([*(start_xy_m + i * spacing_m * direction), params[i].size_m[2] / 2 + 1e-4]),
            yaw_rad + np.pi / 2,
        )
        for i in range(n)
    ]


__all__ = [
    "BRICKS_PER_LAYER",
    "BRICK_SIZE_M",
    "N_BRICKS",
    "N_LAYERS",
    "WOOD_COLORS",
    "BrickParams",
    "add_brick",
    "domino_poses",
    "sample_brick",
    "tower_poses",
]
