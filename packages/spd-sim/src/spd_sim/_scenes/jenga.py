"""Jenga: 54 bricks as a tower, or laid out for dominoes, criss-cross and handovers."""

from __future__ import annotations

import mujoco
import numpy as np

from spd_sim._assets import jenga
from spd_sim._errors import UnknownNameError
from spd_sim._sampling import Sampler
from spd_sim._scene import SceneObject

LAYOUTS = ("tower", "loose", "row")
BRICK_CONTACTS = tuple(c.value for c in jenga.BrickContacts)


def build(spec: mujoco.MjSpec, sampler: Sampler, options: dict) -> list[SceneObject]:
    """options: `layout` in LAYOUTS (default tower), `n_bricks` for loose/row layouts (default 54 / 12),
    `brick_contacts` in BRICK_CONTACTS (default "pads"; "box" is the reference model, see `_assets.jenga`)."""
    layout = options.get("layout", "tower")
    if layout not in LAYOUTS:
        raise ValueError(f"unknown jenga layout {layout!r}; valid: {LAYOUTS}")
    contacts_name = options.get("brick_contacts", jenga.BrickContacts.PADS.value)
    if contacts_name not in BRICK_CONTACTS:
        raise UnknownNameError("jenga brick_contacts model", contacts_name, BRICK_CONTACTS)
    contacts = jenga.BrickContacts(contacts_name)
    n = jenga.N_BRICKS if layout == "tower" else int(options.get("n_bricks", 12))
    friction = sampler.uniform("jenga/friction", 0.35, 0.55)
    params = [jenga.sample_brick(sampler, f"brick_{i:02d}", friction) for i in range(n)]
    if layout == "tower":
        center = sampler.uniform_vec("jenga/tower_xy_m", [0.40, -0.04], [0.46, 0.04])
        yaw = sampler.uniform("jenga/tower_yaw_rad", -0.3, 0.3)
        poses = jenga.tower_poses(center, yaw, params)
    elif layout == "row":
        start = sampler.uniform_vec("jenga/row_start_xy_m", [0.30, -0.20], [0.34, -0.16])
        yaw = sampler.uniform("jenga/row_yaw_rad", np.pi / 2 - 0.15, np.pi / 2 + 0.15)
        poses = jenga.domino_poses(start, yaw, n, 0.035, params)
    else:  # loose: bricks scattered flat on the table, on a jittered grid so they never overlap
        poses = []
        order = sampler.permutation("jenga/loose_order", 24)
        for i in range(n):
            cell = order[i % 24]
            gx, gy = cell % 4, cell // 4
            base = np.array([0.28 + 0.09 * gx, -0.25 + 0.1 * gy])
            jitter = sampler.uniform_vec(f"brick_{i:02d}/loose_jitter_m", [-0.01, -0.01], [0.01, 0.01])
            yaw_i = sampler.uniform(f"brick_{i:02d}/loose_yaw_rad", -0.4, 0.4)
            z = params[i].size_m[2] / 2 + 1e-4 + (i // 24) * 0.02
            poses.append((np.array([*(base + jitter), z]), yaw_i))
    objects = []
    for i, (p, (pos, yaw_i)) in enumerate(zip(params, poses, strict=True)):
        name = f"brick_{i:02d}"
        jenga.add_brick(spec, name, p, pos, yaw_i, contacts)
        objects.append(SceneObject(body=name, kind="jenga_brick", instance_id=i + 1))
    return objects
