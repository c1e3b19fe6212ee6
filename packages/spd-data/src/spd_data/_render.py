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
import json
import os
import sys
import time
import zlib
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Literal

import h5py
import mujoco
import numpy as np

from spd_data._errors import InvalidConfigError, MissingDependencyError, RenderError
from spd_data._training_format import (
    EpisodeEntry,
    image_codec,
    read_index,
    rebuild_index,
    source_file,
    task_scene_model,
    write_images,
)
from spd_sim import CAMERA_NAMES, D405

VISUAL_GROUPS = (0, 1, 2)
COLLISION_GROUP = 3
_HIDDEN_GROUP = 5
STATE_SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    """Image size of both renderers: spd-sim's camera (`spd_sim.D405`, 224 x 168). The field of view is the
    model camera's own (`cam_fovy`, set from `D405.fovy_deg` by spd-sim), read by MuJoCo and MuJoCo Warp."""

    width_px: int = D405.width_px
    height_px: int = D405.height_px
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


def segmentation_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of `model` for id-colour (segmentation) rendering with `mujoco.Renderer`: no multisampled
    offscreen buffer (`vis.quality.offsamples = 0`), so every pixel holds exactly one geom's id colour.
    With multisampling the resolve averages the id colours of the geoms that meet at an edge, on drivers
    that multisample id colours (NVIDIA's EGL): such a pixel decodes to another geom, or to an id past
    the scene's geoms (`IndexError` inside `mujoco.Renderer.render`)."""
    m = copy.copy(model)
    m.vis.quality.offsamples = 0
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
            # masks come from a second renderer without a multisample buffer: resolving one averages the
            # id colours of neighbouring geoms at edges (NVIDIA's EGL does), which decodes to ids of other
            # or no geoms (past the scene's geoms: mujoco.Renderer raises IndexError)
            self._seg_renderer = mujoco.Renderer(
                segmentation_model(self.model), config.height_px, config.width_px
            )
            self._seg_renderer.enable_segmentation_rendering()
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
        self._seg_renderer.close()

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
            for k, cam in enumerate(self._cam_ids):
                self._seg_renderer.update_scene(d, camera=cam, scene_option=self._option)
                try:
                    seg = self._seg_renderer.render()
                except IndexError as e:
                    raise RenderError(
                        f"segmentation of camera {self.config.cameras[k]!r} read back an id colour that names "
                        f"no geom of the scene ({e}): the OpenGL driver blended id colours"
                    ) from e
                geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
                masks[b, k] = geom_ids_to_instances(geom, self.instances)
        return rgb, masks

    def render_async(self, states: np.ndarray, spec: int = STATE_SPEC) -> _Rendered:
        """The same interface as `WarpBatchRenderer.render_async`; renders at once."""
        return _Rendered(self.render_batch(states, spec))


@dataclasses.dataclass
class _Rendered:
    frames: tuple[np.ndarray, np.ndarray]

    def wait(self) -> tuple[np.ndarray, np.ndarray]:
        return self.frames


class WarpBatchRenderer:
    """MuJoCo Warp backend: up to `nworld` states per call, one per parallel world.

    `device` is a Warp device name ("cuda:0", "cpu"); None uses Warp's default (the GPU when present).

    Two ways to get frames:
    * `render_batch(states)`: synchronous; returns new arrays.
    * `render_async(states)` then `.wait()` on what it returns: the work is queued on the device (state
      upload, kinematics, BVH refit, render, packing, copy into page-locked host memory) and the call
      returns at once, so the host can compress and write the previous batch meanwhile. `.wait()` returns
      views of one of `slots` page-locked buffers, valid until `slots` more `render_async` calls (with
      `reference=True` it renders at once and only copies into those buffers).

    `reference=True` (the default) is the first implementation: per-state `mj_setState` on the host, and
    per camera `mujoco_warp.get_rgb` / `get_segmentation` + `pack_camera` and two synchronous copies.
    `reference=False`, the fused path, reads qpos/mocap straight out of the state rows, packs all cameras
    in one kernel (`pack_frames`) and copies RGB and masks back in one block each. Both give identical
    frames on Warp's CPU device (tested); the bench's `--render-parts` compares them on the GPU
    (`fused_equals_reference`), and the fused path becomes the default once that has run there.
    """

    backend = "warp"

    def __init__(
        self,
        model: mujoco.MjModel,
        nworld: int,
        config: RenderConfig = RenderConfig(),
        device: str | None = None,
        *,
        reference: bool = True,
        slots: int = 2,
    ):
        try:
            import mujoco_warp as mjw
            import warp as wp

            from spd_data._warp_kernels import pack_camera, pack_frames
        except ImportError as e:
            raise MissingDependencyError("mujoco_warp", "render", "the Warp batch renderer") from e
        self._pack_camera, self._pack_frames = pack_camera, pack_frames
        wp.config.quiet = True  # Warp's per-module load lines go to stdout; `Progress` reports on stderr
        self._mjw, self._wp = mjw, wp
        self.config = config
        self.nworld = int(nworld)
        self.reference = bool(reference)
        self.model = render_model(model)
        self.instances = instance_map(model)
        self._cam_ids = _camera_ids(model, config.cameras)
        self._device = wp.get_device(device)
        self._state_size = mujoco.mj_stateSize(self.model, STATE_SPEC)
        k, h, w = len(self._cam_ids), config.height_px, config.width_px
        self._frame_shape = (k, h, w)
        with wp.ScopedDevice(self._device):
            self._m = mjw.put_model(self.model)
            self._d = mjw.make_data(self.model, nworld=self.nworld)
            self._rc = mjw.create_render_context(
                self.model,
                nworld=self.nworld,
                cam_res=(w, h),
                render_rgb=True,
                render_depth=False,
                render_seg=True,
                enabled_geom_groups=list(VISUAL_GROUPS),
                cam_active=list(self._cam_ids),
            )
            lut = np.concatenate([[0], self.instances.geom_instance]).astype(np.int16)
            self._lut = wp.array(lut, dtype=wp.int16)
            # all cameras of a world side by side, in the layout the host arrays have
            self._rgb_dev = wp.zeros((self.nworld, k, h * w * 3), dtype=wp.uint8)
            self._mask_dev = wp.zeros((self.nworld, k, h * w), dtype=wp.int16)
            if self.reference:
                shape = (self.nworld, h, w)
                self._rgb_out = wp.zeros(shape, dtype=wp.vec3f)
                self._seg_out = wp.zeros(shape, dtype=wp.vec2i)
                self._rgb_u8 = [wp.zeros((*shape, 3), dtype=wp.uint8) for _ in range(k)]
                self._mask16 = [wp.zeros(shape, dtype=wp.int16) for _ in range(k)]
        self._host = mujoco.MjData(self.model)
        self._qpos = np.zeros((self.nworld, self.model.nq), np.float32)
        self._mocap_pos = np.zeros((self.nworld, max(self.model.nmocap, 1), 3), np.float32)
        self._mocap_quat = np.zeros((self.nworld, max(self.model.nmocap, 1), 4), np.float32)
        self._nslots = max(1, int(slots))
        self._slots: list[tuple[Any, Any]] = []  # page-locked (rgb, mask) host buffers, made on first use
        self._next_slot = 0

    def close(self) -> None:
        self._slots = []

    def _set_states(self, states: np.ndarray, spec: int) -> None:
        """Per-world qpos and mocap of the first len(states) worlds (float32, host side)."""
        b, m = len(states), self.model
        if self.reference:
            for i, state in enumerate(states):
                mujoco.mj_setState(m, self._host, state, spec)
                self._qpos[i] = self._host.qpos
                if m.nmocap:
                    self._mocap_pos[i] = self._host.mocap_pos
                    self._mocap_quat[i] = self._host.mocap_quat
            return
        qpos, mocap_pos, mocap_quat = _qpos_mocap_of(m, states, spec)
        self._qpos[:b] = qpos
        if mocap_pos is not None:  # as mj_setState: a component not in the spec keeps its value
            self._mocap_pos[:b] = mocap_pos
        if mocap_quat is not None:
            self._mocap_quat[:b] = mocap_quat

    def _queue(self, states: np.ndarray, spec: int) -> int:
        """Upload states and queue kinematics, BVH refit, render and packing; returns the batch size."""
        wp, mjw = self._wp, self._mjw
        states = np.atleast_2d(np.asarray(states))
        b = len(states)
        if b > self.nworld:
            raise InvalidConfigError(f"batch of {b} states exceeds nworld={self.nworld}")
        if states.shape[1] != mujoco.mj_stateSize(self.model, spec):
            raise InvalidConfigError(
                f"state rows of {states.shape[1]} values, but spec {spec} of this model has "
                f"{mujoco.mj_stateSize(self.model, spec)}"
            )
        self._set_states(states, spec)
        c = self.config
        with wp.ScopedDevice(self._device):
            self._d.qpos.assign(self._qpos)
            if self.model.nmocap:
                self._d.mocap_pos.assign(self._mocap_pos)
                self._d.mocap_quat.assign(self._mocap_quat)
            mjw.kinematics(self._m, self._d)
            mjw.camlight(self._m, self._d)
            mjw.refit_bvh(self._m, self._d, self._rc)
            mjw.render(self._m, self._d, self._rc)
            if self.reference:
                k, h, w = self._frame_shape
                for i in range(k):
                    mjw.get_rgb(self._rc, i, self._rgb_out)
                    mjw.get_segmentation(self._rc, i, self._seg_out)
                    wp.launch(
                        self._pack_camera,
                        dim=(b, c.height_px, c.width_px),
                        inputs=[self._rgb_out, self._seg_out, self._lut, int(mujoco.mjtObj.mjOBJ_GEOM)],
                        outputs=[self._rgb_u8[i], self._mask16[i]],
                    )
            else:
                k, h, w = self._frame_shape
                wp.launch(
                    self._pack_frames,
                    dim=(b, k, h * w),
                    inputs=[
                        self._rc.rgb_data,
                        self._rc.seg_data,
                        self._rc.rgb_adr,
                        self._rc.seg_adr,
                        self._lut,
                        int(mujoco.mjtObj.mjOBJ_GEOM),
                    ],
                    outputs=[self._rgb_dev, self._mask_dev],
                )
        return b

    def _shaped(self, rgb: np.ndarray, masks: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
        k, h, w = self._frame_shape
        return rgb[:b].reshape(b, k, h, w, 3), masks[:b].reshape(b, k, h, w)

    def render_batch(self, states: np.ndarray, spec: int = STATE_SPEC) -> tuple[np.ndarray, np.ndarray]:
        """(B <= nworld, S) mj_getState rows -> rgb (B, K, H, W, 3) uint8, masks (B, K, H, W) int16."""
        b = self._queue(states, spec)
        with self._wp.ScopedDevice(self._device):
            if self.reference:
                return self._reference_frames(b)
            # one contiguous copy each, straight into new arrays of the final layout
            return self._shaped(self._rgb_dev[:b].numpy(), self._mask_dev[:b].numpy(), b)

    def render_async(self, states: np.ndarray, spec: int = STATE_SPEC) -> PendingFrames:
        """Queue a batch; `.wait()` on the result gives (rgb, masks) views of a page-locked buffer, valid
        until `slots` more calls (see the class)."""
        wp = self._wp
        b = self._queue(states, spec)
        with wp.ScopedDevice(self._device):
            if not self._slots:
                pinned = self._device.is_cuda
                k, h, w = self._frame_shape
                for _ in range(self._nslots):
                    self._slots.append(
                        (
                            wp.empty(
                                (self.nworld, k, h * w * 3), dtype=wp.uint8, device="cpu", pinned=pinned
                            ),
                            wp.empty((self.nworld, k, h * w), dtype=wp.int16, device="cpu", pinned=pinned),
                        )
                    )
            rgb_h, mask_h = self._slots[self._next_slot]
            self._next_slot = (self._next_slot + 1) % self._nslots
            if self.reference:
                rgb, masks = self._reference_frames(b)
                rgb_h.numpy()[:b] = rgb.reshape(b, *rgb_h.shape[1:])
                mask_h.numpy()[:b] = masks.reshape(b, *mask_h.shape[1:])
                return PendingFrames(self, None, rgb_h, mask_h, b)
            n_rgb = b * rgb_h.shape[1] * rgb_h.shape[2]
            n_mask = b * mask_h.shape[1] * mask_h.shape[2]
            wp.copy(rgb_h, self._rgb_dev, count=n_rgb)  # asynchronous on the device's stream
            wp.copy(mask_h, self._mask_dev, count=n_mask)
            event = wp.Event() if self._device.is_cuda else None
            if event is not None:
                wp.record_event(event)
        return PendingFrames(self, event, rgb_h, mask_h, b)

    def _reference_frames(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        k, h, w = self._frame_shape
        rgb = np.empty((b, k, h, w, 3), np.uint8)
        masks = np.empty((b, k, h, w), np.int16)
        for i in range(k):
            rgb[:, i] = self._rgb_u8[i][:b].numpy()
            masks[:, i] = self._mask16[i][:b].numpy()
        return rgb, masks


@dataclasses.dataclass
class PendingFrames:
    """A batch queued by `WarpBatchRenderer.render_async`; `wait()` blocks until its frames are on the host."""

    renderer: WarpBatchRenderer
    event: Any
    rgb_host: Any
    mask_host: Any
    n: int

    def wait(self) -> tuple[np.ndarray, np.ndarray]:
        if self.event is not None:
            self.renderer._wp.synchronize_event(self.event)
        return self.renderer._shaped(self.rgb_host.numpy(), self.mask_host.numpy(), self.n)


def _qpos_mocap_of(
    model: mujoco.MjModel, states: np.ndarray, spec: int = STATE_SPEC
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """qpos (B, nq), mocap_pos (B, nmocap, 3), mocap_quat (B, nmocap, 4) of (B, S) `mj_getState(spec)` rows,
    sliced out of the rows (what `mj_setState` would set); None for a mocap component the spec lacks."""
    from spd_data._sim_episode import state_layout

    layout = state_layout(model, spec)
    if "qpos" not in layout:
        raise InvalidConfigError(f"state spec {spec} has no qpos: the renderer needs joint positions")
    b = len(states)
    out: list[np.ndarray | None] = [states[:, slice(*layout["qpos"])]]
    for name in ("mocap_pos", "mocap_quat"):
        has = model.nmocap and name in layout
        out.append(states[:, slice(*layout[name])].reshape(b, model.nmocap, -1) if has else None)
    return out[0], out[1], out[2]


Backend = Literal["cpu", "warp"]


def make_renderer(
    model: mujoco.MjModel,
    backend: Backend = "cpu",
    *,
    nworld: int = 64,
    config: RenderConfig = RenderConfig(),
    device: str | None = None,
    reference: bool = True,
) -> CpuRenderer | WarpBatchRenderer:
    if backend == "cpu":
        return CpuRenderer(model, config)
    if backend == "warp":
        return WarpBatchRenderer(model, nworld, config, device, reference=reference)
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


class _FrameWriter:
    """Writes rendered image steps into training episode files: chunks are compressed by a thread pool
    (zlib releases the GIL) and stored with `write_direct_chunk`, bypassing HDF5's single-threaded filter
    pipeline, wherever the dataset's layout allows it (one image step per chunk, gzip or no filter);
    otherwise (JPEG images, other layouts) through `write_images` / plain assignment."""

    def __init__(self, files: list[h5py.File], workers: int):
        self.files = files
        self.pool = ThreadPoolExecutor(max(1, workers)) if workers > 0 else None
        self._direct: dict[tuple[int, str], int | None] = {}

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()

    def _direct_level(self, n: int, name: str) -> int | None:
        """-1: store the chunk raw; 0-9: zlib level; None: not writable chunk by chunk."""
        key = (n, name)
        if key not in self._direct:
            ds = self.files[n][name]
            ok = (
                ds.dtype.kind in "ui"
                and ds.chunks == (1, *ds.shape[1:])
                and not ds.shuffle
                and not ds.fletcher32
                and ds.scaleoffset is None
                and ds.compression in ("gzip", None)
                and (name != "images" or image_codec(self.files[n]) in ("gzip", "raw"))
            )
            level = None
            if ok:
                level = -1 if ds.compression is None else int(ds.compression_opts)
            self._direct[key] = level
        return self._direct[key]

    def write(self, ns: np.ndarray, steps: np.ndarray, rgb: np.ndarray, masks: np.ndarray) -> None:
        """Image step steps[j] of file ns[j] <- rgb[j] (K, H, W, 3) uint8, masks[j] (K, H, W) int16."""
        jobs = []  # (j, dataset name, array, level)
        for j, n in enumerate(ns.tolist()):
            for name, arr in (("images", rgb), ("masks", masks)):
                level = self._direct_level(n, name)
                if level is None:
                    if name == "images":
                        write_images(self.files[n], int(steps[j]), arr[j])
                    else:
                        self.files[n][name][int(steps[j])] = arr[j]
                else:
                    jobs.append((j, name, arr, level))

        def compress(job):
            j, _, arr, level = job
            a = np.ascontiguousarray(arr[j])
            return a.tobytes() if level < 0 else zlib.compress(a, level)

        chunks = self.pool.map(compress, jobs) if self.pool is not None else map(compress, jobs)
        for (j, name, arr, _), data in zip(jobs, chunks):
            offset = (int(steps[j]),) + (0,) * (arr.ndim - 1)
            self.files[int(ns[j])][name].id.write_direct_chunk(offset, data)
        for n in np.unique(ns).tolist():
            f = self.files[n]
            rendered = f["rendered"][:]
            rendered[steps[ns == n]] = True
            f["rendered"][:] = rendered
            f.flush()


def render_dataset(
    dataset: str | os.PathLike,
    build_model: Callable[[dict[str, Any]], Any] = task_scene_model,
    *,
    backend: str = "cpu",
    nworld: int = 64,
    device: str | None = None,
    progress: bool = True,
    max_frames: int | None = None,
    shard: tuple[int, int] = (0, 1),
    workers: int | None = None,
    reference: bool = True,
    processes: int = 1,
) -> int:
    """Render images and masks of every sim episode in `dataset` not rendered yet; returns the image steps
    rendered (each one frame per camera).

    `processes` > 1 splits the unrendered episodes over that many processes (spawned; each its own
    renderer, e.g. its own EGL context, `MUJOCO_GL` inherited; `build_model` must pickle), episode k to
    process k mod n, each with its share of the `workers` compression threads, then rebuilds the index
    once: the same files as one process (tested), on every core of a many-core machine.

    Episodes that share a scene model (hash of the compiled model) are rendered together: their unrendered
    image steps are packed `nworld` per batch, one per Warp world, across episode boundaries (the CPU
    backend renders them in turn). After each batch the images, masks and `rendered` flags are flushed, so
    a stopped render resumes at the first unrendered image step. `build_model` maps the task sample to the
    scene MjModel (or (model, state)); the default rebuilds it from spd-sim's task registry
    (`task_scene_model`). `max_frames` (image steps) stops early (tests, benches).

    The host gathers the states of all unrendered steps once (no per-state HDF5 reads), and compresses
    chunks with `workers` threads (default: one per core), written with `write_direct_chunk`.
    `reference=False` selects the Warp renderer's fused path (`WarpBatchRenderer`): the device then renders
    batch i + 1 while the host compresses and writes batch i. It equals the reference path on Warp's CPU
    device (tested) and becomes the default once it has run on a GPU.

    `shard=(k, n)`: render only the episodes whose position among the unrendered sim episodes is k mod n
    (one process per GPU, see `render_dataset_sharded`); only the unsharded call rebuilds the index.
    """
    import hashlib

    from spd_data._sim_episode import read_sim_episode

    k_shard, n_shard = shard
    if not (n_shard >= 1 and 0 <= k_shard < n_shard):
        raise ValueError(f"shard must be (k, n) with 0 <= k < n, got {shard}")
    if processes < 1:
        raise InvalidConfigError(f"processes must be >= 1 (1: render in this process), got {processes}")
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    root = Path(dataset)
    entries, _ = read_index(root)
    todo = [e for e in entries if e.source_kind == "sim" and not e.rendered][k_shard::n_shard]
    if processes > 1 and len(todo) > 1:
        if max_frames is not None or n_shard != 1:
            raise InvalidConfigError("processes > 1 renders whole datasets: give no max_frames or shard")
        n = min(processes, len(todo))
        return _render_in_processes(
            root, build_model, backend, nworld, [device] * n, max(1, workers // n), reference, progress
        )
    # group by scene model so that one renderer (one set of Warp worlds) serves many episodes
    groups: dict[str, tuple[Any, list[tuple[EpisodeEntry, Any]]]] = {}
    total = 0
    for e in todo:
        src = read_sim_episode(source_file(root, e.source_path))  # root-relative in the files
        built = build_model(src.task_sample)
        model = built[0] if isinstance(built, tuple) else built
        buf = np.empty(mujoco.mj_sizeModel(model), np.uint8)
        mujoco.mj_saveModel(model, None, buf)
        key = hashlib.sha1(buf.tobytes()).hexdigest()
        groups.setdefault(key, (model, []))[1].append((e, src))
        with h5py.File(root / e.file, "r") as f:
            total += int((~f["rendered"][:]).sum())
    label = "render" if n_shard == 1 else f"render shard {k_shard}/{n_shard}"
    bar = Progress(total if max_frames is None else min(total, max_frames), label, progress)
    done = submitted = 0
    stopped = False
    for model, items in groups.values():
        if stopped:
            break
        renderer = make_renderer(model, backend, nworld=nworld, device=device, reference=reference)
        inst_json = json.dumps(instance_map(model).to_json())
        files = [h5py.File(root / e.file, "r+") for e, _ in items]
        writer = _FrameWriter(files, workers)
        try:
            # every unrendered image step of the group: (file, image step, state), read once per file
            ns, steps, states = [], [], []
            for n, f in enumerate(files):
                f.attrs["instances_json"] = inst_json
                idx = np.flatnonzero(~f["rendered"][:])
                ticks = f["source_index/tick"][:][idx * int(f.attrs["image_stride"])]
                ns.append(np.full(len(idx), n))
                steps.append(idx)
                states.append(np.asarray(items[n][1].state)[ticks])
            if not ns:
                continue
            ns_all, steps_all, states_all = np.concatenate(ns), np.concatenate(steps), np.concatenate(states)
            pending = None
            b0 = 0
            while True:
                job = None
                if b0 < len(ns_all) and not stopped:
                    size = nworld if max_frames is None else min(nworld, max_frames - submitted)
                    if size <= 0:
                        stopped = True
                    else:
                        sl = slice(b0, b0 + size)
                        job = (ns_all[sl], steps_all[sl], renderer.render_async(states_all[sl]))
                        b0 += size
                        submitted += len(job[0])
                if pending is not None:  # written while the device renders `job`
                    p_ns, p_steps, frames = pending
                    writer.write(p_ns, p_steps, *frames.wait())
                    done += len(p_ns)
                    touched = ",".join(items[n][0].episode_id for n in np.unique(p_ns).tolist())
                    bar.update(len(p_ns), touched[:40])
                if job is None:
                    break
                pending = job
        finally:
            writer.close()
            for f in files:
                f.close()
            renderer.close()
    bar.close()
    if n_shard == 1 and not stopped:
        rebuild_index(root)
    return done


def _render_in_processes(
    dataset: Path,
    build_model: Callable[[dict[str, Any]], Any],
    backend: str,
    nworld: int,
    devices: list[str | None],
    workers: int,
    reference: bool,
    progress: bool,
) -> int:
    """One spawned process per entry of `devices`, process k rendering shard (k, n) of the unrendered
    episodes with `workers` compression threads (shard 0 shows progress); then one index rebuild."""
    import multiprocessing as mp

    n = len(devices)
    jobs = [
        (str(dataset), build_model, backend, nworld, d, k, n, workers, reference, progress and k == 0)
        for k, d in enumerate(devices)
    ]
    with mp.get_context("spawn").Pool(n) as pool:
        frames = sum(pool.map(_render_shard, jobs))
    rebuild_index(dataset)
    return frames


def _render_shard(args: tuple) -> int:
    dataset, build_model, backend, nworld, device, k, n, workers, reference, progress = args
    return render_dataset(
        dataset,
        build_model,
        backend=backend,
        nworld=nworld,
        device=device,
        shard=(k, n),
        progress=progress,
        workers=workers,
        reference=reference,
    )


def render_dataset_sharded(
    dataset: str | os.PathLike,
    devices: list[str],
    build_model: Callable[[dict[str, Any]], Any] = task_scene_model,
    *,
    backend: str = "warp",
    nworld: int = 64,
    reference: bool = True,
) -> int:
    """`render_dataset` split over several devices ("cuda:0", "cuda:1", ...): one process per device,
    each rendering the episodes of its shard (shard 0 shows progress) with its share of the cores for
    compression, then one index rebuild. Returns the image steps rendered in all."""
    if not devices:
        raise ValueError("render_dataset_sharded needs at least one device")
    workers = max(1, (os.cpu_count() or 1) // len(devices))
    return _render_in_processes(
        Path(dataset), build_model, backend, nworld, list(devices), workers, reference, True
    )
