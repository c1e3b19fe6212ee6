"""Rendering of sim states: 224 x 168 RGB for the three cameras plus instance segmentation masks.

Two backends behind one interface, `render_batch(states (B, S)) -> (rgb (B, K, H, W, 3) uint8,
masks (B, K, H, W) int16)`, K = cameras in `spd_sim.CAMERA_NAMES` order:

* `CpuRenderer`: `mujoco.Renderer` (OpenGL; `MUJOCO_GL=egl` headless), one frame at a time.
* `WarpBatchRenderer`: MuJoCo Warp's batch ray-cast renderer, B states in B parallel worlds (GPU, or
  Warp's CPU device). Needs the `render` extra (`mujoco-warp`).

Both render a copy of the scene model (`render_model`) in which every body shows its visual geoms (groups
0-2), and a body that has none shows its collision geoms (group 3) instead: the offline Menagerie stand-ins
have no visual meshes. The copy also sets `noslip_iterations = 0`, which `mujoco_warp.put_model` requires
(rendering needs kinematics and `camlight` only, never physics), and turns shadows off (Warp's default;
shadow maps cost ~3x on a software OpenGL renderer).

Masks hold instance ids (`InstanceMap`): 0 = background, then one id per world geom (table, floor, ...)
and one per top-level body (each arm+hand, each free object), mapped from the renderer's per-pixel geom
id through `geom_bodyid` and `body_rootid`.

`render_dataset` re-renders the sim episodes of a training dataset, shows progress and resumes where it
stopped (see `training_format`).
"""

from __future__ import annotations

import copy
import dataclasses
import os
import sys
import time
from typing import Any, Literal

import mujoco
import numpy as np

from spd_data._errors import InvalidConfigError, MissingDependencyError, RenderError
from spd_sim import CAMERA_NAMES

VISUAL_GROUPS = (0, 1, 2)
COLLISION_GROUP = 3
_HIDDEN_GROUP = 5
STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    width_px: int = 224
    height_px: int = 168
    cameras: tuple[str, ...] = CAMERA_NAMES


@dataclasses.dataclass(frozen=True)
class InstanceMap:
    """Instance id of every geom; id 0 is the background (no geom hit)."""

    geom_instance: np.ndarray
    """(ngeom,) int16 instance id of each geom (>= 1)."""
    names: tuple[str, ...]
    """names[i] = name of instance i ("background", a world geom's name, or a top-level body's name)."""
    kinds: tuple[str, ...]
    """kinds[i] in {"background", "static", "robot", "object"}."""

    def ids_of_kind(self, kind: str) -> list[int]:
        return [i for i, k in enumerate(self.kinds) if k == kind]

    def to_json(self) -> dict[str, Any]:
        return {"names": list(self.names), "kinds": list(self.kinds)}


def instance_map(model: mujoco.MjModel) -> InstanceMap:
    """Instances of `model`: world geoms one each ("static"), top-level bodies one each ("robot" when named
    `left_*`/`right_*` as spd-sim names the robot, else "object")."""
    from spd_sim import robot_geom_filter

    names, kinds = ["background"], ["background"]
    geom_instance = np.zeros(model.ngeom, np.int16)
    root_instance: dict[int, int] = {}
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        root = int(model.body_rootid[body])
        if root == 0:  # a geom of the world body: its own static instance
            names.append(model.geom(g).name or f"world_geom_{g}")
            kinds.append("static")
            geom_instance[g] = len(names) - 1
            continue
        if root not in root_instance:
            name = model.body(root).name or f"body_{root}"
            names.append(name)
            kinds.append("robot" if robot_geom_filter(name) else "object")
            root_instance[root] = len(names) - 1
        geom_instance[g] = root_instance[root]
    if len(names) > np.iinfo(np.int16).max:
        raise InvalidConfigError(f"{len(names)} instances do not fit int16 masks")
    return InstanceMap(geom_instance, tuple(names), tuple(kinds))


def render_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A render copy of `model`: visual geoms shown, collision geoms only for bodies without visuals, and
    `noslip_iterations = 0` (required by `mujoco_warp.put_model`; no physics runs on it)."""
    m = copy.copy(model)
    group = model.geom_group
    visual = np.isin(group, VISUAL_GROUPS)
    has_visual = np.zeros(model.nbody, bool)
    np.logical_or.at(has_visual, model.geom_bodyid[visual], True)
    show_collision = (group == COLLISION_GROUP) & ~has_visual[model.geom_bodyid]
    m.geom_group[:] = np.where(visual, group, np.where(show_collision, 2, _HIDDEN_GROUP))
    m.opt.noslip_iterations = 0
    m.light_castshadow[:] = 0  # Warp renders without shadows by default; both backends then agree
    return m


def _camera_ids(model: mujoco.MjModel, cameras: tuple[str, ...]) -> list[int]:
    ids = []
    for name in cameras:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        if i < 0:
            valid = [model.cam(j).name for j in range(model.ncam)]
            raise InvalidConfigError(f"model has no camera {name!r}; cameras: {', '.join(valid)}")
        ids.append(i)
    return ids


def geom_ids_to_instances(seg_geom: np.ndarray, instances: InstanceMap) -> np.ndarray:
    """Per-pixel geom ids (-1 = background) -> int16 instance ids (0 = background)."""
    lut = np.concatenate([[0], instances.geom_instance]).astype(np.int16)
    return lut[np.asarray(seg_geom) + 1]


def _load_triton_before_mesa() -> None:
    """Mesa's llvmpipe (the EGL/OSMesa software renderer) and Triton (torch.compile, FlexAttention) each
    carry their own LLVM, and loading Triton after Mesa segfaults the process. Rendering and training share a
    process in `spd demo` and `spd deploy`, so load Triton first when it is installed."""
    import importlib.util

    if importlib.util.find_spec("triton") is not None:
        import triton  # noqa: F401


class CpuRenderer:
    """`mujoco.Renderer` backend. `render_batch` renders states one after another."""

    backend = "cpu"

    def __init__(self, model: mujoco.MjModel, config: RenderConfig = RenderConfig()):
        self.config = config
        self.model = render_model(model)
        self.instances = instance_map(model)
        self._cam_ids = _camera_ids(model, config.cameras)
        self._data = mujoco.MjData(self.model)
        _load_triton_before_mesa()
        try:
            self._renderer = mujoco.Renderer(self.model, config.height_px, config.width_px)
        except mujoco.FatalError as e:
            raise RenderError(
                f"mujoco.Renderer could not create an OpenGL context ({e}); headless machines need "
                f"MUJOCO_GL=egl (or osmesa) set before mujoco is first imported (now "
                f"MUJOCO_GL={os.environ.get('MUJOCO_GL')!r})"
            ) from e
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = [1, 1, 1, 0, 0, 0]

    def close(self) -> None:
        self._renderer.close()

    def render_batch(self, states: np.ndarray, spec: int = STATE_SPEC) -> tuple[np.ndarray, np.ndarray]:
        """(B, S) mj_getState rows -> rgb (B, K, H, W, 3) uint8, masks (B, K, H, W) int16."""
        states = np.atleast_2d(states)
        c = self.config
        rgb = np.empty((len(states), len(self._cam_ids), c.height_px, c.width_px, 3), np.uint8)
        masks = np.empty((len(states), len(self._cam_ids), c.height_px, c.width_px), np.int16)
        r, d = self._renderer, self._data
        for b, state in enumerate(states):
            mujoco.mj_setState(self.model, d, state, spec)
            mujoco.mj_kinematics(self.model, d)
            mujoco.mj_camlight(self.model, d)
            for k, cam in enumerate(self._cam_ids):
                r.update_scene(d, camera=cam, scene_option=self._option)
                rgb[b, k] = r.render()
            r.enable_segmentation_rendering()
            for k, cam in enumerate(self._cam_ids):
                r.update_scene(d, camera=cam, scene_option=self._option)
                seg = r.render()
                geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
                masks[b, k] = geom_ids_to_instances(geom, self.instances)
            r.disable_segmentation_rendering()
        return rgb, masks


class WarpBatchRenderer:
    """MuJoCo Warp backend: up to `nworld` states per call, one per parallel world.

    `device` is a Warp device name ("cuda:0", "cpu"); None uses Warp's default (the GPU when present).
    """

    backend = "warp"

    def __init__(
        self,
        model: mujoco.MjModel,
        nworld: int,
        config: RenderConfig = RenderConfig(),
        device: str | None = None,
    ):
        try:
            import mujoco_warp as mjw
            import warp as wp

            from spd_data._warp_kernels import pack_camera
        except ImportError as e:
            raise MissingDependencyError("mujoco_warp", "render", "the Warp batch renderer") from e
        self._pack_camera = pack_camera
        wp.config.quiet = True  # Warp's per-module load lines go to stdout; `Progress` reports on stderr
        self._mjw, self._wp = mjw, wp
        self.config = config
        self.nworld = int(nworld)
        self.model = render_model(model)
        self.instances = instance_map(model)
        self._cam_ids = _camera_ids(model, config.cameras)
        self._device = wp.get_device(device)
        self._state_size = mujoco.mj_stateSize(self.model, STATE_SPEC)
        with wp.ScopedDevice(self._device):
            self._m = mjw.put_model(self.model)
            self._d = mjw.make_data(self.model, nworld=self.nworld)
            self._rc = mjw.create_render_context(
                self.model,
                nworld=self.nworld,
                cam_res=(config.width_px, config.height_px),
                render_rgb=True,
                render_depth=False,
                render_seg=True,
                enabled_geom_groups=list(VISUAL_GROUPS),
                cam_active=list(self._cam_ids),
            )
            shape = (self.nworld, config.height_px, config.width_px)
            self._rgb_out = wp.zeros(shape, dtype=wp.vec3f)
            self._seg_out = wp.zeros(shape, dtype=wp.vec2i)
            lut = np.concatenate([[0], self.instances.geom_instance]).astype(np.int16)
            self._lut = wp.array(lut, dtype=wp.int16)
            k = len(self._cam_ids)
            self._rgb_u8 = [wp.zeros((*shape, 3), dtype=wp.uint8) for _ in range(k)]
            self._mask16 = [wp.zeros(shape, dtype=wp.int16) for _ in range(k)]
        self._host = mujoco.MjData(self.model)
        self._qpos = np.zeros((self.nworld, self.model.nq), np.float32)
        self._mocap_pos = np.zeros((self.nworld, max(self.model.nmocap, 1), 3), np.float32)
        self._mocap_quat = np.zeros((self.nworld, max(self.model.nmocap, 1), 4), np.float32)

    def close(self) -> None:
        pass

    def render_batch(self, states: np.ndarray, spec: int = STATE_SPEC) -> tuple[np.ndarray, np.ndarray]:
        """(B <= nworld, S) mj_getState rows -> rgb (B, K, H, W, 3) uint8, masks (B, K, H, W) int16."""
        wp, mjw = self._wp, self._mjw
        states = np.atleast_2d(states)
        b = len(states)
        if b > self.nworld:
            raise InvalidConfigError(f"batch of {b} states exceeds nworld={self.nworld}")
        for i, state in enumerate(states):
            mujoco.mj_setState(self.model, self._host, state, spec)
            self._qpos[i] = self._host.qpos
            if self.model.nmocap:
                self._mocap_pos[i] = self._host.mocap_pos
                self._mocap_quat[i] = self._host.mocap_quat
        c = self.config
        rgb = np.empty((b, len(self._cam_ids), c.height_px, c.width_px, 3), np.uint8)
        masks = np.empty((b, len(self._cam_ids), c.height_px, c.width_px), np.int16)
        with wp.ScopedDevice(self._device):
            self._d.qpos.assign(self._qpos)
            if self.model.nmocap:
                self._d.mocap_pos.assign(self._mocap_pos)
                self._d.mocap_quat.assign(self._mocap_quat)
            mjw.kinematics(self._m, self._d)
            mjw.camlight(self._m, self._d)
            mjw.refit_bvh(self._m, self._d, self._rc)
            mjw.render(self._m, self._d, self._rc)
            # Unpack and convert on the device; only uint8 RGB + int16 masks of the b used worlds come back.
            for k in range(len(self._cam_ids)):
                mjw.get_rgb(self._rc, k, self._rgb_out)
                mjw.get_segmentation(self._rc, k, self._seg_out)
                wp.launch(
                    self._pack_camera,
                    dim=(b, c.height_px, c.width_px),
                    inputs=[self._rgb_out, self._seg_out, self._lut, int(mujoco.mjtObj.mjOBJ_GEOM)],
                    outputs=[self._rgb_u8[k], self._mask16[k]],
                )
            for k in range(len(self._cam_ids)):
                rgb[:, k] = self._rgb_u8[k][:b].numpy()
                masks[:, k] = self._mask16[k][:b].numpy()
        return rgb, masks


Backend = Literal["cpu", "warp"]


def make_renderer(
    model: mujoco.MjModel,
    backend: Backend = "cpu",
    *,
    nworld: int = 64,
    config: RenderConfig = RenderConfig(),
    device: str | None = None,
) -> CpuRenderer | WarpBatchRenderer:
    if backend == "cpu":
        return CpuRenderer(model, config)
    if backend == "warp":
        return WarpBatchRenderer(model, nworld, config, device)
    raise InvalidConfigError(f"unknown render backend {backend!r}; valid backends: cpu, warp")


class Progress:
    """One-line progress on stderr: done/total frames, frames per second, ETA."""

    def __init__(self, total: int, label: str, enabled: bool = True, stream=None):
        # `stream=None` means sys.stderr as it is when the progress starts (not at import time), so a
        # redirected or captured stderr is honoured.
        self.total, self.label, self.enabled = total, label, enabled
        self.stream = sys.stderr if stream is None else stream
        self.done = 0
        self._t0 = time.monotonic()

    def update(self, n: int, note: str = "") -> None:
        self.done += n
        if not self.enabled:
            return
        dt = max(time.monotonic() - self._t0, 1e-9)
        rate = self.done / dt
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        self.stream.write(
            f"\r{self.label}: {self.done}/{self.total} frames, {rate:.1f}/s, ETA {eta:.0f} s {note}   "
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
