"""Cups: six stacking cups, nested in upside-down stacks, built into a pyramid, or standing loose.

Options (all optional):
    layout: str    "nested" (default): mouth-down nests of `stacks` cups, in a row across the table;
                   "pyramid": an upside-down pyramid of `rows` (bottom row first);
                   "scattered": cups standing upright in random places
    stacks: list   nest sizes for "nested" (default [3, 3]); they sum to the number of cups
    rows: list     pyramid rows for "pyramid" (default [3, 2, 1])
Cup bodies are `cup_0` ... `cup_5`. In a mouth-down nest the lowest cup (on the table) is the innermost.
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_sim._assets import cups
from spd_sim._sampling import Sampler
from spd_sim._scene import SceneObject
from spd_sim._scenes.placement import scatter_xy

LAYOUTS = ("nested", "pyramid", "scattered")


def build(spec: mujoco.MjSpec, sampler: Sampler, options: dict) -> list[SceneObject]:
    layout = options.get("layout", "nested")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown cups layout {layout!r}; valid: {LAYOUTS}")
    params = cups.sample_cup_set(sampler, "cups")
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    if layout == "nested":
        stacks = [int(n) for n in options.get("stacks", (3, 3))]
        if any(n < 1 for n in stacks) or not 1 <= sum(stacks) <= cups.N_CUPS:
            raise ValueError(f"stacks must be positive and sum to at most {cups.N_CUPS}, got {stacks}")
        center = sampler.uniform_vec("cups/nest_center_xy_m", [0.36, -0.03], [0.42, 0.03])
        spacing = sampler.uniform("cups/nest_spacing_m", 0.14, 0.18)
        for j, n in enumerate(stacks):
            y = (j - (len(stacks) - 1) / 2) * spacing
            for k in range(n):
                yaw = sampler.uniform(f"cups/cup_{len(poses)}/yaw_rad", -np.pi, np.pi)
                z = params.inverted_height_m + k * params.nest_pitch_m + 1e-4 + k * 2e-4
                poses.append((np.array([center[0], center[1] + y, z]), cups.yawed(cups.INVERTED_QUAT, yaw)))
    elif layout == "pyramid":
        rows = tuple(int(n) for n in options.get("rows", (3, 2, 1)))
        center = sampler.uniform_vec("cups/pyramid_center_xy_m", [0.38, -0.04], [0.44, 0.04])
        yaw = np.pi / 2 + sampler.uniform("cups/pyramid_yaw_rad", -0.2, 0.2)
        for i, pos in enumerate(cups.pyramid_positions_m(params, center, yaw, rows)):
            cup_yaw = sampler.uniform(f"cups/cup_{i}/yaw_rad", -np.pi, np.pi)
            poses.append((pos, cups.yawed(cups.INVERTED_QUAT, cup_yaw)))
    else:
        xy = scatter_xy(sampler, "cups/scatter", cups.N_CUPS, cell_m=0.11, footprint_m=0.105)
        for i, p in enumerate(xy):
            yaw = sampler.uniform(f"cups/cup_{i}/yaw_rad", -np.pi, np.pi)
            poses.append((np.array([*p, 1e-4]), cups.yawed(cups.UPRIGHT_QUAT, yaw)))
    objects = []
    for i, (pos, quat) in enumerate(poses):
        cups.add_cup(spec, f"cup_{i}", params, pos, quat)
        objects.append(SceneObject(body=f"cup_{i}", kind="cup", instance_id=i + 1))
    return objects
