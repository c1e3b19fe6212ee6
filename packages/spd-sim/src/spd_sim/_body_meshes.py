"""Triangle meshes of every body of a compiled model, for renderers outside MuJoCo (Viser, the WebXR client).

Each body's geoms are merged into one mesh expressed in the BODY frame, with per-vertex RGBA colours, so a
client needs only one pose (position + w-x-y-z quaternion) per body and frame.

Which geoms are drawn: the visual ones (geom groups 0-2). A body that has no visual geom falls back to its
collision geoms (group 3): Menagerie's offline stand-ins carry no visual meshes, and a body must never
vanish from view because of that.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import trimesh

VISUAL_GROUPS = (0, 1, 2)
COLLISION_GROUP = 3


@dataclasses.dataclass(frozen=True)
class BodyMesh:
    """One body's merged geometry. `vertices_m` (V, 3) float32 in the body frame, `faces` (F, 3) uint32,
    `colors_rgba` (V, 4) uint8."""

    body_id: int
    body_name: str
    vertices_m: np.ndarray
    faces: np.ndarray
    colors_rgba: np.ndarray

    @property
    def mean_color_rgba(self) -> np.ndarray:
        return self.colors_rgba.mean(axis=0).astype(np.uint8)


def _primitive(model: mujoco.MjModel, g: int) -> trimesh.Trimesh | None:
    t = model.geom_type[g]
    size = model.geom_size[g]
    G = mujoco.mjtGeom
    if t == G.mjGEOM_BOX:
        return trimesh.creation.box(extents=2 * size)
    if t == G.mjGEOM_SPHERE:
        return trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    if t == G.mjGEOM_CAPSULE:
        return trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[12, 8])
    if t == G.mjGEOM_CYLINDER:
        return trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=24)
    if t == G.mjGEOM_ELLIPSOID:
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        sphere.apply_scale(size)
        return sphere
    if t == G.mjGEOM_PLANE:
        ext = [2 * (size[0] or 5.0), 2 * (size[1] or 5.0), 0.002]
        box = trimesh.creation.box(extents=ext)
        box.apply_translation([0, 0, -0.001])
        return box
    if t == G.mjGEOM_MESH:
        mid = model.geom_dataid[g]
        v0, nv = model.mesh_vertadr[mid], model.mesh_vertnum[mid]
        f0, nf = model.mesh_faceadr[mid], model.mesh_facenum[mid]
        return trimesh.Trimesh(
            model.mesh_vert[v0 : v0 + nv].copy(), model.mesh_face[f0 : f0 + nf].copy(), process=False
        )
    return None  # heightfields, SDFs: not drawn


def _geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return np.clip(np.asarray(rgba) * 255, 0, 255).astype(np.uint8)


def drawn_geoms(model: mujoco.MjModel, body_id: int) -> list[int]:
    """Geoms of `body_id` to draw: visual ones, else collision ones (see module docstring)."""
    geoms = [
        g
        for g in range(model.body_geomadr[body_id], model.body_geomadr[body_id] + model.body_geomnum[body_id])
    ]
    visual = [g for g in geoms if model.geom_group[g] in VISUAL_GROUPS and model.geom_rgba[g][3] > 0]
    if visual:
        return visual
    return [g for g in geoms if model.geom_group[g] == COLLISION_GROUP]


def body_meshes(model: mujoco.MjModel, include_world: bool = True) -> list[BodyMesh]:
    """Merged meshes of every body that has something to draw, in body frames."""
    out = []
    for b in range(model.nbody):
        if b == 0 and not include_world:
            continue
        parts, colors = [], []
        for g in drawn_geoms(model, b):
            mesh = _primitive(model, g)
            if mesh is None:
                continue
            T = np.eye(4)
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, model.geom_quat[g])
            T[:3, :3] = rot.reshape(3, 3)
            T[:3, 3] = model.geom_pos[g]
            mesh.apply_transform(T)
            parts.append(mesh)
            colors.append(np.repeat(_geom_rgba(model, g)[None], len(mesh.vertices), axis=0))
        if not parts:
            continue
        merged = trimesh.util.concatenate(parts) if len(parts) > 1 else parts[0]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body_{b}"
        out.append(
            BodyMesh(
                body_id=b,
                body_name=name,
                vertices_m=np.asarray(merged.vertices, dtype=np.float32),
                faces=np.asarray(merged.faces, dtype=np.uint32),
                colors_rgba=np.concatenate(colors),
            )
        )
    return out


def render_geom_groups(model: mujoco.MjModel) -> np.ndarray:
    """(6,) uint8 `mjvOption.geomgroup` flags for mujoco.Renderer: groups 0-2, plus 3 if any body would
    otherwise show nothing (offline stand-ins); pair with `hide_collision_duplicates` if both exist."""
    flags = np.zeros(6, dtype=np.uint8)
    flags[list(VISUAL_GROUPS)] = 1
    for b in range(model.nbody):
        geoms = drawn_geoms(model, b)
        if geoms and model.geom_group[geoms[0]] == COLLISION_GROUP:
            flags[COLLISION_GROUP] = 1
            break
    return flags
