"""Giving a compound object (several primitive geoms on one body) a chosen total mass.

MuJoCo derives each geom's mass from its volume and `density`; `set_total_mass` gives every geom of the
object the same density so that the volumes sum to the requested mass (overlaps between parts count twice,
which only shifts a few percent of mass into the joints of a part).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np


def geom_volume_m3(geom: mujoco.MjsGeom) -> float:
    """Volume of a primitive geom (box, sphere, capsule, cylinder, ellipsoid) from its `size` [m^3]."""
    s = geom.size
    t = geom.type
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        return float(8.0 * s[0] * s[1] * s[2])
    if t == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(4.0 / 3.0 * np.pi * s[0] ** 3)
    if t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return float(np.pi * s[0] ** 2 * (2.0 * s[1] + 4.0 / 3.0 * s[0]))
    if t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return float(np.pi * s[0] ** 2 * 2.0 * s[1])
    if t == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return float(4.0 / 3.0 * np.pi * s[0] * s[1] * s[2])
    raise ValueError(f"geom type {t} has no closed-form volume here; use a primitive")


def set_total_mass(geoms: Sequence[mujoco.MjsGeom], mass_kg: float) -> float:
    """Set one density on all `geoms` so their masses sum to `mass_kg`; returns that density [kg/m^3].

    A `fromto` capsule's length is only known after compilation, so pass its half-length in `size[1]`.
    """
    volume = sum(geom_volume_m3(g) for g in geoms)
    density = mass_kg / volume
    for g in geoms:
        g.density = density
    return density
