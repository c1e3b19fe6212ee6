"""Mugs: mugs with handles on the table in front of the hands, and a mug tree to hang them on.

Options (all optional):
    n_mugs: int   default 1 (at most 4)
Mug bodies are `mug_0`, ...; the tree is the static body `mug_tree` (`SceneObject.free` False).
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_sim._assets import mugs
from spd_sim._sampling import Sampler
from spd_sim._scene import SceneObject
from spd_sim._scenes.placement import scatter_xy

MAX_MUGS = 4


def build(spec: mujoco.MjSpec, sampler: Sampler, options: dict) -> list[SceneObject]:
    n = int(options.get("n_mugs", 1))
    if not 1 <= n <= MAX_MUGS:
        raise ValueError(f"mugs scene takes 1 to {MAX_MUGS} mugs, got {n}")
    tree_xy = sampler.uniform_vec("mugs/tree_xy_m", [0.50, -0.06], [0.56, 0.06])
    tree_yaw = sampler.uniform("mugs/tree_yaw_rad", -0.3, 0.3)
    mugs.add_mug_tree(spec, np.array([*tree_xy, 0.0]), tree_yaw)
    params = [mugs.sample_mug(sampler, f"mug_{i}") for i in range(n)]
    # Mugs (<= 90 mm + handle) in 13 cm cells in the front half of the table, clear of the tree's base.
    xy = scatter_xy(
        sampler,
        "mugs/scatter",
        n,
        cell_m=0.13,
        footprint_m=0.125,
        x_range_m=(0.22, 0.44),
        y_range_m=(-0.32, 0.32),
    )
    objects = [SceneObject(body=mugs.TREE_NAME, kind="mug_tree", instance_id=n + 1, free=False)]
    for i, (p, pos_xy) in enumerate(zip(params, xy, strict=True)):
        yaw = sampler.uniform(f"mug_{i}/yaw_rad", -np.pi, np.pi)
        mugs.add_mug(spec, f"mug_{i}", p, np.array([*pos_xy, 1e-4]), yaw)
        objects.insert(i, SceneObject(body=f"mug_{i}", kind="mug", instance_id=i + 1))
    return objects
