"""A live browser view of a scene with Viser: every body as a mesh, camera frustums, updated as the sim runs.

Needs the `viz` extra (`pip install spd-sim[viz]`). Binds to 127.0.0.1 unless told otherwise.

    view = SceneView(server, scene.model)   # adds meshes once
    view.update(scene.data)                 # moves them (call at up to 60 Hz)
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import mujoco
import numpy as np

from spd_sim._body_meshes import BodyMesh, MeshTexture, body_meshes, mesh_textures
from spd_sim._errors import MissingDependencyError
from spd_sim._robot import CAMERA_NAMES, D405
from spd_sim.rates import CONTROL_DT_S


def _import_viser():
    try:
        import viser
    except ImportError as e:
        raise MissingDependencyError("viser", "viz", "the Viser view") from e
    return viser


class SceneView:
    """Viser scene nodes mirroring a MuJoCo model: one frame + mesh per body, frustums for SPD's cameras."""

    def __init__(
        self,
        server,
        model: mujoco.MjModel,
        root: str = "/sim",
        show_cameras: bool = True,
        mujoco_lights: bool = True,
    ):
        """`mujoco_lights`: light the scene as the model does (`mirror_lights`) instead of Viser's default
        environment map, whose reflections wash pale colours out to white."""
        self.server = server
        self.model = model
        self.root = root
        self._frames: dict[int, object] = {}
        self._cams: dict[int, object] = {}
        if mujoco_lights:
            mirror_lights(server, model, f"{root}/lights")
        meshes = body_meshes(model)
        textures = mesh_textures(model, meshes)
        for mesh in meshes:
            path = f"{root}/{mesh.body_name}"
            frame = server.scene.add_frame(path, show_axes=False)
            _add_body_mesh(server, path, mesh, textures)
            self._frames[mesh.body_id] = frame
        if show_cameras:
            aspect = D405.width_px / D405.height_px
            for name in CAMERA_NAMES:
                cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
                if cid < 0:
                    continue
                self._cams[cid] = server.scene.add_camera_frustum(
                    f"{root}/cameras/{name}",
                    fov=np.deg2rad(D405.fovy_deg),
                    aspect=aspect,
                    scale=0.03,
                    color=(40, 120, 255),
                )

    def update(self, data: mujoco.MjData) -> None:
        """Move every body (and camera frustum) to its pose in `data` (world frame, w-x-y-z)."""
        with self.server.atomic():
            for b, frame in self._frames.items():
                frame.position = data.xpos[b]
                frame.wxyz = data.xquat[b]
            for c, handle in self._cams.items():
                # MuJoCo cameras look along -z with +y up; Viser frustums along +z with -y up (OpenCV).
                R = data.cam_xmat[c].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
                q = np.zeros(4)
                mujoco.mju_mat2Quat(q, R.flatten())
                handle.position = data.cam_xpos[c]
                handle.wxyz = q


_ANY_INTERFACE = ("0.0.0.0", "::", "")


def served_url(host: str, port: int, scheme: str = "http") -> str:
    """The URL a server bound to `host`:`port` is reached at: this machine's LAN address when bound to every
    interface (0.0.0.0 or ::), the bound host otherwise."""
    if host in _ANY_INTERFACE:
        host = _lan_address()
    if ":" in host:
        host = f"[{host}]"
    return f"{scheme}://{host}:{port}"


def viser_url(server) -> str:
    """The URL of a running `viser.ViserServer`: its real port (Viser moves on when the asked one is taken)
    and its real host (see `served_url`)."""
    return served_url(server.get_host(), server.get_port())


def _lan_address() -> str:
    """This machine's address on its default route (no packet is sent)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect(("192.0.2.1", 9))  # TEST-NET-1: only selects the outgoing interface
            return sock.getsockname()[0]
        except OSError:
            return socket.gethostname()


def mirror_lights(server, model: mujoco.MjModel, root: str = "/lights") -> None:
    """Replace Viser's environment map and default lights with the model's: its directional and spot
    lights as directional lights (fixed to the world), plus an ambient light for the model's ambient terms
    and its camera-fixed headlight (which Viser cannot attach to the camera). three.js divides diffuse
    light by pi, so intensities are MuJoCo's times pi."""
    server.scene.configure_environment_map(hdri=None, environment_intensity=0.0)
    server.scene.configure_default_lights(enabled=False)
    head = model.vis.headlight
    ambient = float(np.mean(head.ambient)) + float(np.mean(head.diffuse)) * HEADLIGHT_AS_AMBIENT
    ambient += float(np.sum(np.mean(model.light_ambient, axis=1))) if model.nlight else 0.0
    server.scene.add_light_ambient(f"{root}/ambient", intensity=np.pi * LIGHT_EXPOSURE * ambient)
    for i in range(model.nlight):
        direction = np.asarray(model.light_dir[i], dtype=np.float64)
        direction /= max(np.linalg.norm(direction), 1e-9)
        # A Viser directional light shines along its local -z: rotate -z onto the light's direction.
        q = np.zeros(4)
        mujoco.mju_quatZ2Vec(q, -direction)
        server.scene.add_light_directional(
            f"{root}/light_{i}",
            intensity=np.pi * LIGHT_EXPOSURE * float(np.mean(model.light_diffuse[i])),
            wxyz=tuple(q),
            position=tuple(model.light_pos[i]),
        )


LIGHT_EXPOSURE = 0.6
"""MuJoCo's lights add up past 1 on surfaces facing them (MuJoCo clips those to white); Viser tone-maps the
excess into washed-out, desaturated pale colours. Scaled by this, pale plates and clear bottles keep
their tint."""
HEADLIGHT_AS_AMBIENT = 0.7
"""Share of the headlight's diffuse intensity added as ambient light (its mean over surfaces facing the
viewer, roughly)."""


def _add_body_mesh(server, path: str, mesh: BodyMesh, textures: dict[int, MeshTexture]) -> None:
    """One Viser mesh per part of `mesh` under `path`: plain parts as simple meshes in their colour,
    textured ones as glTF meshes whose base colour texture is the MuJoCo texture times the part colour."""
    import trimesh
    from PIL import Image

    f0 = 0
    for i, part in enumerate(mesh.parts):
        faces = mesh.faces[f0 : f0 + part.n_faces]
        f0 += part.n_faces
        used, local = np.unique(faces, return_inverse=True)
        vertices, faces = mesh.vertices_m[used], local.reshape(-1, 3).astype(np.uint32)
        rgba = part.rgba
        opacity = float(rgba[3]) / 255.0 if rgba[3] < 255 else None
        if part.texture_id < 0 or mesh.uv is None:
            server.scene.add_mesh_simple(
                f"{path}/mesh_{i}",
                vertices=vertices,
                faces=faces,
                color=tuple(int(c) for c in rgba[:3]),
                opacity=opacity,
                flat_shading=True,
            )
            continue
        uv = mesh.uv[used].astype(np.float64)
        uv[:, 1] = 1.0 - uv[:, 1]  # trimesh's v points up the image; glTF export flips it back to row 0
        material = trimesh.visual.material.PBRMaterial(
            baseColorTexture=Image.fromarray(textures[part.texture_id].rgba),
            baseColorFactor=[int(c) for c in rgba],
            metallicFactor=0.0,
            roughnessFactor=0.8,
            doubleSided=True,
        )
        tm = trimesh.Trimesh(
            vertices, faces, visual=trimesh.visual.TextureVisuals(uv=uv, material=material), process=False
        )
        server.scene.add_mesh_trimesh(f"{path}/mesh_{i}", tm)


def serve_scene(
    scene,
    host: str = "127.0.0.1",
    port: int = 8080,
    duration_s: float | None = None,
    ready: threading.Event | None = None,
    stop: threading.Event | None = None,
    announce: Callable[[str], None] | None = None,
) -> None:
    """Serve `scene` (an `spd_sim.Scene`) in Viser and step it in real time, robot holding its home pose.

    GUI: pause/resume and reset. Runs until `duration_s` passes, `stop` is set, or Ctrl-C. `announce` gets
    the URL the server actually has (`viser_url`) once it serves.
    """
    viser = _import_viser()
    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.scene.set_up_direction("+z")
    # Start where an operator stands: across the table, looking back at the robot.
    server.initial_camera.position = (1.25, 0.0, 0.75)
    server.initial_camera.look_at = (0.3, 0.0, 0.1)
    view = SceneView(server, scene.model)
    paused = server.gui.add_checkbox("Pause", initial_value=False)
    reset = server.gui.add_button("Reset")
    prompt = getattr(scene, "prompt", None)
    server.gui.add_markdown(f"**{scene.name}**" + (f": {prompt}" if prompt else ""))
    sim_time = server.gui.add_number("Sim time [s]", initial_value=0.0, disabled=True)

    @reset.on_click
    def _(_event) -> None:
        scene.set_state(scene.initial_state)

    view.update(scene.data)
    if announce is not None:
        announce(viser_url(server))
    if ready is not None:
        ready.set()
    t_start = time.monotonic()
    next_tick = t_start
    try:
        while (duration_s is None or time.monotonic() - t_start < duration_s) and not (
            stop and stop.is_set()
        ):
            if not paused.value:
                scene.step()
                view.update(scene.data)
                sim_time.value = round(float(scene.data.time), 2)
            next_tick += CONTROL_DT_S
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                next_tick = time.monotonic()  # running behind real time: don't try to catch up
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
