"""Triangle meshes of every body of a compiled model, for renderers outside MuJoCo (Viser, the WebXR client).

Each body's geoms are merged into one mesh expressed in the BODY frame, so a client needs only one pose
(position + w-x-y-z quaternion) per body and frame. The mesh carries what MuJoCo draws:

* colour: each geom's RGBA as MuJoCo's renderer picks it (the geom's `rgba` unless it is the default and the
  geom has a material, then the material's), one `MeshPart` per (texture, colour) with its faces contiguous;
* textures: a part whose material has an RGB texture carries UV coordinates, computed as MuJoCo's OpenGL
  renderer maps it (explicit mesh texture coordinates; else object-linear 2-D mapping with the material's
  `texrepeat`/`texuniform`; cube textures by the OpenGL cube-map face rule), and `mesh_textures` gives the
  images. Texture colour is modulated by (multiplied with) the part colour, as in MuJoCo.

Texture images (`MeshTexture.rgba`) are stored as MuJoCo uploads them: row 0 is texture coordinate v = 0
(OpenGL's t = 0). A cube texture is sent as its six faces stacked in MuJoCo's order (+x, -x, +y, -y, +z, -z),
each `width` square, and UVs address that atlas: v = (face + t) / 6.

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
DEFAULT_GEOM_RGBA = (0.5, 0.5, 0.5, 1.0)
"""MuJoCo's default geom rgba: a geom with a material and this rgba is drawn in the material's colour."""
CUBE_FACES = 6
"""Faces of a cube texture, in MuJoCo's order +x, -x, +y, -y, +z, -z."""


@dataclasses.dataclass(frozen=True)
class MeshPart:
    """A run of `n_faces` consecutive faces of a `BodyMesh` drawn in one colour and texture."""

    n_faces: int
    rgba: np.ndarray
    """(4,) uint8: the colour MuJoCo draws (multiplies the texture, if any)."""
    texture_id: int
    """MuJoCo texture id (a key of `mesh_textures`), or -1: plain colour."""


@dataclasses.dataclass(frozen=True)
class MeshTexture:
    """A MuJoCo texture as an RGBA image for renderers that take UV coordinates."""

    texture_id: int
    name: str
    cube: bool
    """True: MuJoCo cube texture, `rgba` holds the six faces stacked (see module docstring)."""
    rgba: np.ndarray
    """(height, width, 4) uint8, row 0 at v = 0."""


@dataclasses.dataclass(frozen=True)
class BodyMesh:
    """One body's merged geometry: `vertices_m` (V, 3) float32 in the body frame, `faces` (F, 3) uint32,
    `uv` (V, 2) float32 texture coordinates (None when no part is textured), `parts` covering the faces in
    order."""

    body_id: int
    body_name: str
    vertices_m: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None
    parts: tuple[MeshPart, ...]

    @property
    def colors_rgba(self) -> np.ndarray:
        """(V, 4) uint8 per-vertex colour (each vertex belongs to one part)."""
        out = np.zeros((len(self.vertices_m), 4), np.uint8)
        f0 = 0
        for part in self.parts:
            out[self.faces[f0 : f0 + part.n_faces].reshape(-1)] = part.rgba
            f0 += part.n_faces
        return out

    @property
    def texture_ids(self) -> set[int]:
        return {p.texture_id for p in self.parts if p.texture_id >= 0}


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


def geom_rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    """(4,) uint8: the colour MuJoCo's renderer gives geom `g` (see `DEFAULT_GEOM_RGBA`)."""
    mat = model.geom_matid[g]
    rgba = model.geom_rgba[g]
    if mat >= 0 and np.allclose(rgba, DEFAULT_GEOM_RGBA):
        rgba = model.mat_rgba[mat]
    return np.clip(np.round(np.asarray(rgba) * 255), 0, 255).astype(np.uint8)


def geom_texture(model: mujoco.MjModel, g: int) -> int:
    """The MuJoCo texture id drawn on geom `g` (its material's RGB texture), or -1."""
    mat = model.geom_matid[g]
    if mat < 0:
        return -1
    tex = int(model.mat_texid[mat, mujoco.mjtTextureRole.mjTEXROLE_RGB])
    if tex >= 0 and model.tex_type[tex] == mujoco.mjtTexture.mjTEXTURE_SKYBOX:
        return -1
    return tex


def _texgen_coords(model: mujoco.MjModel, g: int, p_geom: np.ndarray) -> np.ndarray:
    """(N, 3) the object coordinates MuJoCo's texture generation sees: primitives are drawn as unit shapes
    scaled by the geom size, meshes (and planes) in metres."""
    t = model.geom_type[g]
    size = np.asarray(model.geom_size[g], dtype=np.float64)
    G = mujoco.mjtGeom
    if t in (G.mjGEOM_MESH, G.mjGEOM_PLANE):
        return p_geom
    if t in (G.mjGEOM_SPHERE,):
        size = np.array([size[0]] * 3)
    elif t in (G.mjGEOM_CAPSULE, G.mjGEOM_CYLINDER):
        size = np.array([size[0], size[0], size[1]])
    return p_geom / np.maximum(size, 1e-9)


def _cube_uv(corners: np.ndarray) -> np.ndarray:
    """(F, 3, 3) texgen coordinates of each triangle's corners -> (F, 3, 2) UVs in the six-face atlas.

    Each triangle takes the cube face of its centroid's major axis (exact for boxes), then the OpenGL
    cube-map rule per corner: face +x (s, t) = (-z, -y), -x (z, -y), +y (x, z), -y (x, -z), +z (x, -y),
    -z (-x, -y), each divided by |major| and mapped from [-1, 1] to [0, 1]."""
    centroid = corners.mean(axis=1)
    axis = np.argmax(np.abs(centroid), axis=1)
    positive = centroid[np.arange(len(axis)), axis] >= 0
    face = 2 * axis + (~positive)
    x, y, z = corners[..., 0], corners[..., 1], corners[..., 2]
    sc_tc = {
        0: (-z, -y),
        1: (z, -y),
        2: (x, z),
        3: (x, -z),
        4: (x, -y),
        5: (-x, -y),
    }
    ma = np.abs(np.take_along_axis(corners, axis[:, None, None].repeat(3, 1), axis=2)[..., 0])
    ma = np.maximum(ma, 1e-9)
    uv = np.zeros(corners.shape[:2] + (2,))
    for f, (sc, tc) in sc_tc.items():
        sel = face == f
        s = np.clip((sc[sel] / ma[sel] + 1) / 2, 0, 1)
        t = np.clip((tc[sel] / ma[sel] + 1) / 2, 0, 1)
        uv[sel, :, 0] = s
        uv[sel, :, 1] = (f + t) / CUBE_FACES
    return uv


def _planar_uv(model: mujoco.MjModel, g: int, corners: np.ndarray) -> np.ndarray:
    """2-D texture, object-linear: s = 0.5 sx x - 0.5, t = -0.5 sy y - 0.5 (MuJoCo's planes, repeat)."""
    mat = model.geom_matid[g]
    scl = np.array(model.mat_texrepeat[mat], dtype=np.float64)
    size = model.geom_size[g]
    if model.geom_type[g] in (mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_PLANE):
        scl = np.where(size[:2] > 0, scl / np.maximum(size[:2], 1e-9), scl)
    if model.mat_texuniform[mat]:
        scl = np.where(size[:2] > 0, scl * size[:2], scl)
    uv = np.empty(corners.shape[:2] + (2,))
    uv[..., 0] = 0.5 * scl[0] * corners[..., 0] - 0.5
    uv[..., 1] = -0.5 * scl[1] * corners[..., 1] - 0.5
    return uv


def _textured_triangles(model: mujoco.MjModel, g: int, tex: int) -> tuple[np.ndarray, np.ndarray] | None:
    """(F * 3, 3) unwelded corner positions in the geom frame and their (F * 3, 2) UVs, or None."""
    G = mujoco.mjtGeom
    if model.geom_type[g] == G.mjGEOM_MESH:
        mid = model.geom_dataid[g]
        v0, f0, nf = model.mesh_vertadr[mid], model.mesh_faceadr[mid], model.mesh_facenum[mid]
        faces = model.mesh_face[f0 : f0 + nf]
        corners = model.mesh_vert[v0 + faces].astype(np.float64)  # (F, 3, 3)
        tadr = model.mesh_texcoordadr[mid]
        if tadr >= 0 and model.tex_type[tex] == mujoco.mjtTexture.mjTEXTURE_2D:
            tfaces = model.mesh_facetexcoord[f0 : f0 + nf]
            uv = model.mesh_texcoord[tadr + tfaces].astype(np.float64)
            return corners.reshape(-1, 3), uv.reshape(-1, 2)
    else:
        mesh = _primitive(model, g)
        if mesh is None:
            return None
        corners = np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces)]
    obj = _texgen_coords(model, g, corners.reshape(-1, 3)).reshape(corners.shape)
    mat = model.geom_matid[g]
    if model.tex_type[tex] == mujoco.mjtTexture.mjTEXTURE_CUBE:
        if model.mat_texuniform[mat]:
            obj = corners * 1.0  # uniform cube mapping: coordinates in metres
        uv = _cube_uv(obj)
    else:
        uv = _planar_uv(model, g, obj)
    return corners.reshape(-1, 3), uv.reshape(-1, 2)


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


def _geom_transform(model: mujoco.MjModel, g: int) -> np.ndarray:
    """4x4 T_body_geom."""
    T = np.eye(4)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.geom_quat[g])
    T[:3, :3] = rot.reshape(3, 3)
    T[:3, 3] = model.geom_pos[g]
    return T


def body_meshes(model: mujoco.MjModel, include_world: bool = True) -> list[BodyMesh]:
    """Merged meshes of every body that has something to draw, in body frames (see module docstring)."""
    out = []
    for b in range(model.nbody):
        if b == 0 and not include_world:
            continue
        # (texture id, rgba bytes) -> list of (vertices (V, 3) body frame, faces (F, 3), uv (V, 2) or None)
        groups: dict[tuple[int, bytes], list[tuple[np.ndarray, np.ndarray, np.ndarray | None]]] = {}
        for g in drawn_geoms(model, b):
            T = _geom_transform(model, g)
            tex = geom_texture(model, g)
            rgba = geom_rgba(model, g)
            if tex >= 0:
                tri = _textured_triangles(model, g, tex)
                if tri is None:
                    continue
                corners, uv = tri
                verts = corners @ T[:3, :3].T + T[:3, 3]
                faces = np.arange(len(verts)).reshape(-1, 3)
            else:
                mesh = _primitive(model, g)
                if mesh is None:
                    continue
                mesh.apply_transform(T)
                verts, faces, uv = np.asarray(mesh.vertices), np.asarray(mesh.faces), None
            groups.setdefault((tex, rgba.tobytes()), []).append((verts, faces, uv))
        if not groups:
            continue
        textured = any(tex >= 0 for tex, _ in groups)
        all_v, all_f, all_uv, parts = [], [], [], []
        n_v = 0
        for (tex, rgba_bytes), pieces in sorted(groups.items(), key=lambda kv: kv[0][0]):
            n_faces = 0
            for verts, faces, uv in pieces:
                all_v.append(verts)
                all_f.append(faces + n_v)
                all_uv.append(uv if uv is not None else np.zeros((len(verts), 2)))
                n_v += len(verts)
                n_faces += len(faces)
            parts.append(MeshPart(n_faces, np.frombuffer(rgba_bytes, np.uint8).copy(), tex))
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body_{b}"
        out.append(
            BodyMesh(
                body_id=b,
                body_name=name,
                vertices_m=np.concatenate(all_v).astype(np.float32),
                faces=np.concatenate(all_f).astype(np.uint32),
                uv=np.concatenate(all_uv).astype(np.float32) if textured else None,
                parts=tuple(parts),
            )
        )
    return out


def mesh_textures(model: mujoco.MjModel, meshes: list[BodyMesh]) -> dict[int, MeshTexture]:
    """The textures `meshes` draw, by MuJoCo texture id, as RGBA images (see module docstring)."""
    out = {}
    for tex in sorted({t for m in meshes for t in m.texture_ids}):
        w, h, nc = int(model.tex_width[tex]), int(model.tex_height[tex]), int(model.tex_nchannel[tex])
        adr = int(model.tex_adr[tex])
        data = np.asarray(model.tex_data[adr : adr + w * h * nc], dtype=np.uint8).reshape(h, w, nc)
        rgba = np.full((h, w, 4), 255, np.uint8)
        if nc >= 3:
            rgba[..., :3] = data[..., :3]
        else:
            rgba[..., :3] = data[..., :1]
        if nc in (2, 4):
            rgba[..., 3] = data[..., -1]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXTURE, tex) or f"texture_{tex}"
        out[tex] = MeshTexture(tex, name, int(model.tex_type[tex]) == mujoco.mjtTexture.mjTEXTURE_CUBE, rgba)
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
