"""Bottles: four bottles of mixed shapes standing in the front half of the table, and a bin behind them.

Options (all optional):
    n_bottles: int   default 4 (at most 6)
    mark: bool       default False: a round mark on the table (static body `mark`), in a grid cell of its own
                     (drawn with the bottles' cells, so no bottle starts on it)
Bottle bodies are `bottle_0`, ...; the bin is the static body `bin` (`SceneObject.free` False).
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_sim._assets import bottles
from spd_sim._sampling import Sampler
from spd_sim._scene import SceneObject
from spd_sim._scenes.placement import scatter_xy

MAX_BOTTLES = 6


def build(spec: mujoco.MjSpec, sampler: Sampler, options: dict) -> list[SceneObject]:
    n = int(options.get("n_bottles", 4))
    if not 1 <= n <= MAX_BOTTLES:
        raise ValueError(f"bottles scene takes 1 to {MAX_BOTTLES} bottles, got {n}")
    bin_params = bottles.sample_bin(sampler)
    bin_xy = sampler.uniform_vec("bin/xy_m", [0.60, -0.08], [0.66, 0.08])
    bin_yaw = sampler.uniform("bin/yaw_rad", -0.2, 0.2)
    bottles.add_bin(spec, bin_params, np.array([*bin_xy, 0.0]), bin_yaw)
    params = [bottles.sample_bottle(sampler, f"bottle_{i}") for i in range(n)]
    mark = bool(options.get("mark", False))
    xy = scatter_xy(
        sampler, "bottles/scatter", n + mark, cell_m=0.10, footprint_m=0.095, x_range_m=(0.22, 0.44)
    )
    if mark:
        bottles.add_mark(spec, np.array([*xy.pop(), 0.0]))
    objects = []
    for i, (p, pos_xy) in enumerate(zip(params, xy, strict=True)):
        yaw = sampler.uniform(f"bottle_{i}/yaw_rad", -np.pi, np.pi)
        bottles.add_bottle(spec, f"bottle_{i}", p, np.array([*pos_xy, 1e-4]), yaw)
        objects.append(SceneObject(body=f"bottle_{i}", kind=f"bottle_{p.shape}", instance_id=i + 1))
    objects.append(SceneObject(body=bottles.BIN_NAME, kind="bin", instance_id=n + 1, free=False))
    if mark:
        objects.append(SceneObject(body=bottles.MARK_NAME, kind="mark", instance_id=n + 2, free=False))
    return objects
