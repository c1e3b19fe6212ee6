"""Dishes: plates of several sizes and a dish rack.

Options (all optional):
    layout: str     "table" (default: plates lie flat on the table, one in front of each hand, rack empty)
                    or "racked" (plates stand in random rack slots)
    n_plates: int   default 2; at most 2 for "table", at most the rack's slots for "racked"
Plate bodies are `plate_0`, `plate_1`, ...; the rack is the static body `dish_rack` (`SceneObject.free` False).
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_sim._assets import dishes
from spd_sim._sampling import Sampler
from spd_sim._scene import SceneObject

LAYOUTS = ("table", "racked")
RACK = dishes.RackParams(n_slots=6)


def build(spec: mujoco.MjSpec, sampler: Sampler, options: dict) -> list[SceneObject]:
    layout = options.get("layout", "table")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown dishes layout {layout!r}; valid: {LAYOUTS}")
    n = int(options.get("n_plates", 2))
    limit = 2 if layout == "table" else RACK.n_slots
    if not 1 <= n <= limit:
        raise ValueError(f"dishes layout {layout!r} takes 1 to {limit} plates, got {n}")
    rack_xy = sampler.uniform_vec("dishes/rack_xy_m", [0.53, -0.04], [0.58, 0.04])
    rack_yaw = sampler.uniform("dishes/rack_yaw_rad", -0.15, 0.15)
    rack_pos = np.array([*rack_xy, 0.0])
    dishes.add_rack(spec, RACK, rack_pos, rack_yaw)
    plates = [dishes.sample_plate(sampler, f"plate_{i}") for i in range(n)]
    if layout == "table":
        poses = []
        for i in range(n):
            side = 1.0 if i == 0 else -1.0  # plate_0 in front of the left hand, plate_1 the right
            xy = sampler.uniform_vec(f"plate_{i}/xy_m", [0.28, 0.17], [0.33, 0.21]) * [1.0, side]
            yaw = sampler.uniform(f"plate_{i}/yaw_rad", -np.pi, np.pi)
            poses.append((np.array([*xy, 1e-4]), np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])))
    else:
        slots = sampler.permutation("dishes/slots", RACK.n_slots)
        poses = [
            dishes.racked_plate_pose(RACK, rack_pos, rack_yaw, slots[i], p) for i, p in enumerate(plates)
        ]
    objects = []
    for i, (p, (pos, quat)) in enumerate(zip(plates, poses, strict=True)):
        dishes.add_plate(spec, f"plate_{i}", p, pos, quat)
        objects.append(SceneObject(body=f"plate_{i}", kind="plate", instance_id=i + 1))
    objects.append(SceneObject(body=dishes.RACK_NAME, kind="dish_rack", instance_id=n + 1, free=False))
    return objects
