"""Initial placement of loose objects on the table: jittered grid cells so that nothing starts overlapping.

Positions are in the world frame (table top z = 0), within `spd_sim._scene.WORKSPACE_X_M` / `WORKSPACE_Y_M`
unless a region is given. Every random value goes through the sampler under the caller's key.
"""

from __future__ import annotations

import numpy as np

from spd_sim._sampling import Sampler
from spd_sim._scene import WORKSPACE_X_M, WORKSPACE_Y_M


def grid_cells(
    x_range_m: tuple[float, float], y_range_m: tuple[float, float], cell_m: float
) -> list[tuple[float, float]]:
    """Centres of the square cells of side `cell_m` that fit in the region, row-major (x fastest)."""
    nx = int((x_range_m[1] - x_range_m[0]) // cell_m)
    ny = int((y_range_m[1] - y_range_m[0]) // cell_m)
    if nx < 1 or ny < 1:
        raise ValueError(f"region {x_range_m} x {y_range_m} holds no {cell_m} m cell")
    x0 = x_range_m[0] + (x_range_m[1] - x_range_m[0] - nx * cell_m) / 2 + cell_m / 2
    y0 = y_range_m[0] + (y_range_m[1] - y_range_m[0] - ny * cell_m) / 2 + cell_m / 2
    return [(x0 + i * cell_m, y0 + j * cell_m) for j in range(ny) for i in range(nx)]


def scatter_xy(
    sampler: Sampler,
    key: str,
    n: int,
    cell_m: float,
    footprint_m: float,
    x_range_m: tuple[float, float] = WORKSPACE_X_M,
    y_range_m: tuple[float, float] = WORKSPACE_Y_M,
) -> list[np.ndarray]:
    """`n` (x, y) positions [m] in distinct grid cells, each jittered so an object of diameter
    `footprint_m` stays inside its cell (objects never overlap). Draws `{key}/cells` and `{key}/{i}/jitter_m`."""
    cells = grid_cells(x_range_m, y_range_m, cell_m)
    if n > len(cells):
        raise ValueError(f"{n} objects do not fit in {len(cells)} cells of {cell_m} m")
    order = sampler.permutation(f"{key}/cells", len(cells))
    slack = max(0.0, (cell_m - footprint_m) / 2)
    out = []
    for i in range(n):
        jitter = sampler.uniform_vec(f"{key}/{i}/jitter_m", [-slack, -slack], [slack, slack])
        out.append(np.asarray(cells[order[i]]) + jitter)
    return out
