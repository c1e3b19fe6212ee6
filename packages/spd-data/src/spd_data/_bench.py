"""`spd bench data --json`: loader throughput, render throughput and training-format size, one JSON object.

    uv run python -m spd_data._bench                         all parts, progress on stderr
    uv run python -m spd_data._bench --quiet --skip-loader --render-backend warp --warp-device cuda:0 --nworld 512

Parts (each in this process, so ratios compare like with like):
* render: `CpuRenderer` (mujoco.Renderer) and, if mujoco-warp is installed, `WarpBatchRenderer` on a real
  spd-sim scene (default `jenga_tower`, seed 0), 224 x 168, 3 cameras, RGB + instance masks. A "frame" is
  one camera image with its mask.
* storage: a training episode of `--seconds` of that scene with images at every step (gzip-1 chunks of
  rendered frames; the frames cycle through `--render-states` distinct rendered states), bytes per hour by
  dataset and the scaling to 75 h.
* loader: 256-step windows, batch 8, images every 8th step, through `make_loader` with 2 workers against the
  serial baseline (0 workers) and against what training consumes (`--train-batch` samples per step).
* augment: the training augmentations (`augment_batch`: tint, background, mirror) on one training batch of
  32 image steps x 3 cameras built from the rendered frames and their masks, on the training device (CUDA
  when present, else the CPU; timed with CUDA events / perf_counter after a warm-up), at the trainer's
  default probabilities (0.5 each) and with all three on every sample; beside it one training step of
  spd-policy's trainer on the same device (`--aug-train-config`: published on CUDA, small on the CPU; when
  spd-policy is installed), and the augmentation's share of that step. On the CPU the batch defaults to 8
  samples (64 would need ~10 GB of temporaries); the figures scaled to the published batch of 64 are given
  as `..._scaled_to_64`.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

HOURS_PUBLISHED = 75.0
STEPS_PUBLISHED = 8.1e6
FRAMES_PUBLISHED = 24e6


def _pct(x_ms: list[float]) -> dict[str, float]:
    a = np.asarray(x_ms)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)), "n": int(a.size)}


def _log(quiet: bool, msg: str) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def _scene(name: str):
    from spd_sim import tasks

    scene, sample = tasks.reset_task(name, seed=0)
    return scene, sample


def _states(model, data, n: int, seed: int = 0) -> np.ndarray:
    """n integration states of the scene: robot joints spread around home, objects where the task put them."""
    import mujoco

    import spd_sim

    rng = np.random.default_rng(seed)
    adr = spd_sim.joint_qpos_adr(model)
    out = np.empty((n, mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION)))
    q0 = data.qpos.copy()
    for i in range(n):
        data.qpos[:] = q0
        data.qpos[adr] = spd_sim.joints.clip_to_limits(spd_sim.home_qpos() + rng.normal(0, 0.15, 56))
        mujoco.mj_forward(model, data)
        mujoco.mj_getState(model, data, out[i], mujoco.mjtState.mjSTATE_INTEGRATION)
    data.qpos[:] = q0
    return out


def bench_render_cpu(
    model, states: np.ndarray, quiet: bool
) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray]]:
    from spd_data._render import CpuRenderer

    r = CpuRenderer(model)
    r.render_batch(states[:1])  # warm-up (GL context, textures)
    times, rgbs, masks = [], [], []
    for s in states:
        t0 = time.perf_counter()
        rgb, mask = r.render_batch(s[None])
        times.append((time.perf_counter() - t0) * 1e3)
        rgbs.append(rgb[0])
        masks.append(mask[0])
    r.close()
    k = rgbs[0].shape[0]
    total_s = sum(times) / 1e3
    res = {
        "backend": "mujoco.Renderer (OpenGL, MUJOCO_GL=" + os.environ.get("MUJOCO_GL", "") + ")",
        "frames_per_s": len(states) * k / total_s,
        "state_ms": _pct(times),
        "cameras": k,
        "resolution": "224x168",
    }
    _log(quiet, f"render cpu: {res['frames_per_s']:.1f} frames/s (RGB + mask, {k} cameras per state)")
    return res, (np.stack(rgbs), np.stack(masks))


def bench_render_warp(
    model, states: np.ndarray, nworld: int, device: str | None, batches: int, quiet: bool
) -> dict[str, Any]:
    import warp

    warp.config.quiet = True  # Warp prints to stdout, which carries only the JSON object
    from spd_data._render import WarpBatchRenderer

    t0 = time.perf_counter()
    r = WarpBatchRenderer(model, nworld=nworld, device=device)
    batch = states[np.arange(nworld) % len(states)]
    rgb, masks = r.render_batch(batch)  # compiles kernels
    setup_s = time.perf_counter() - t0
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        r.render_batch(batch)
        times.append((time.perf_counter() - t0) * 1e3)
    k = len(r.config.cameras)
    import warp as wp

    res = {
        "backend": "mujoco_warp batch renderer",
        "device": str(wp.get_device(device)) + " " + (wp.get_device(device).name or ""),
        "nworld": nworld,
        "frames_per_s": nworld * k / (float(np.median(times)) / 1e3),
        "batch_ms": _pct(times),
        "setup_s": setup_s,
        "includes": "host->device qpos copy, kinematics, camlight, BVH refit, render, device->host RGB + masks",
    }
    _log(quiet, f"render warp ({res['device']}, nworld {nworld}): {res['frames_per_s']:.1f} frames/s")
    n = len(states)
    return res, (rgb[:n], masks[:n])


def bench_render_parts(
    model, states: np.ndarray, nworlds: list[int], device: str | None, reps: int, quiet: bool
) -> dict[str, Any]:
    """Where a Warp batch goes, per `nworld`: each raw MuJoCo Warp call timed alone (device synchronized
    around it; median of `reps`), the host and copy steps, then `WarpBatchRenderer` as a whole: the
    reference path (per-state `mj_setState`, per-camera `get_rgb`/`get_segmentation` + `pack_camera`, two
    synchronous copies per camera), the default path (`render_batch`: state rows sliced, `pack_frames`,
    one copy each for RGB and masks) and `render_async` back to back (the next batch queued before the
    previous one is collected). `fused_equals_reference` compares the two paths' frames on the device."""
    import gc

    import mujoco
    import warp as wp

    from spd_data._render import STATE_SPEC, WarpBatchRenderer, render_model

    wp.config.quiet = True
    dev = wp.get_device(device)
    rm = render_model(model)
    shown = np.isin(rm.geom_group, (0, 1, 2))
    mesh = shown & (rm.geom_type == mujoco.mjtGeom.mjGEOM_MESH)
    out: dict[str, Any] = {
        "device": f"{dev} {dev.name or ''}",
        "geometry": {
            "geoms_rendered": int(shown.sum()),
            "mesh_geoms": int(mesh.sum()),
            "mesh_triangles": int(sum(rm.mesh_facenum[rm.geom_dataid[g]] for g in np.flatnonzero(mesh))),
            "by_type": {
                mujoco.mjtGeom(int(t)).name: int(((rm.geom_type == t) & shown).sum())
                for t in np.unique(rm.geom_type[shown])
            },
        },
    }

    def timed(fn, n=reps):
        fn()
        wp.synchronize_device(dev)
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            wp.synchronize_device(dev)
            ts.append((time.perf_counter() - t0) * 1e3)
        return float(np.median(ts))

    def one(nw: int) -> dict[str, Any]:
        res: dict[str, Any] = {}
        t0 = time.perf_counter()
        r = WarpBatchRenderer(model, nworld=nw, device=device, reference=True)
        batch = states[np.arange(nw) % len(states)]
        r.render_batch(batch)
        res["setup_s"] = time.perf_counter() - t0
        mjw, k = r._mjw, len(r._cam_ids)
        h, w = r.config.height_px, r.config.width_px
        frames = nw * k
        p: dict[str, float] = {}
        with wp.ScopedDevice(dev):
            qpos = np.zeros((nw, model.nq), np.float32)
            p["upload_qpos"] = timed(lambda: r._d.qpos.assign(qpos))
            p["kinematics"] = timed(lambda: mjw.kinematics(r._m, r._d))
            p["camlight"] = timed(lambda: mjw.camlight(r._m, r._d))
            p["refit_bvh"] = timed(lambda: mjw.refit_bvh(r._m, r._d, r._rc))
            p["render"] = timed(lambda: mjw.render(r._m, r._d, r._rc))

            def unpack_reference():
                for i in range(k):
                    mjw.get_rgb(r._rc, i, r._rgb_out)
                    mjw.get_segmentation(r._rc, i, r._seg_out)
                    wp.launch(
                        r._pack_camera,
                        dim=(nw, h, w),
                        inputs=[r._rgb_out, r._seg_out, r._lut, int(mujoco.mjtObj.mjOBJ_GEOM)],
                        outputs=[r._rgb_u8[i], r._mask16[i]],
                    )

            def pack_fused():
                wp.launch(
                    r._pack_frames,
                    dim=(nw, k, h * w),
                    inputs=[
                        r._rc.rgb_data,
                        r._rc.seg_data,
                        r._rc.rgb_adr,
                        r._rc.seg_adr,
                        r._lut,
                        int(mujoco.mjtObj.mjOBJ_GEOM),
                    ],
                    outputs=[r._rgb_dev, r._mask_dev],
                )

            p["get_rgb_get_segmentation_pack_camera"] = timed(unpack_reference)
            p["pack_frames"] = timed(pack_fused)
            n_copy = max(2, reps // 3)
            p["copy_back_pageable"] = timed(lambda: (r._rgb_dev.numpy(), r._mask_dev.numpy()), n_copy)
            hr = wp.empty(r._rgb_dev.shape, dtype=wp.uint8, device="cpu", pinned=dev.is_cuda)
            hm = wp.empty(r._mask_dev.shape, dtype=wp.int16, device="cpu", pinned=dev.is_cuda)
            p["copy_back_pinned"] = timed(lambda: (wp.copy(hr, r._rgb_dev), wp.copy(hm, r._mask_dev)), n_copy)
        host = []
        for _ in range(3):
            t0 = time.perf_counter()
            for i, s in enumerate(batch):
                mujoco.mj_setState(r.model, r._host, s, STATE_SPEC)
                r._qpos[i] = r._host.qpos
            host.append((time.perf_counter() - t0) * 1e3)
        p["host_mj_setState_loop"] = float(np.median(host))
        res["parts_ms"] = p
        res["per_frame_us"] = {n: v * 1e3 / frames for n, v in p.items()}
        back = (r._rgb_dev.capacity + r._mask_dev.capacity) / 1e9
        res["copy_back_GB_per_s"] = {
            "pinned": back / p["copy_back_pinned"] * 1e3,
            "pageable": back / p["copy_back_pageable"] * 1e3,
        }
        raw = p["kinematics"] + p["camlight"] + p["refit_bvh"] + p["render"]
        res["raw_ms"] = raw
        res["raw_frames_per_s"] = frames / raw * 1e3
        n_batch = max(3, reps // 2)
        ms = timed(lambda: r.render_batch(batch), n_batch)
        res["render_batch_reference"] = {"ms": ms, "frames_per_s": frames / ms * 1e3}
        rgb_ref, masks_ref = r.render_batch(batch)
        r.reference = False
        rgb, masks = r.render_batch(batch)
        res["fused_equals_reference"] = bool(
            np.array_equal(rgb, rgb_ref) and np.array_equal(masks, masks_ref)
        )
        del rgb_ref, masks_ref, rgb, masks
        ms = timed(lambda: r.render_batch(batch), n_batch)
        res["render_batch"] = {"ms": ms, "frames_per_s": frames / ms * 1e3}
        r.render_async(batch).wait()
        t0, prev = time.perf_counter(), None
        for _ in range(reps):
            cur = r.render_async(batch)
            if prev is not None:
                prev.wait()
            prev = cur
        prev.wait()
        res["render_async"] = {"frames_per_s": reps * frames / (time.perf_counter() - t0)}
        res["raw_over_wrapper"] = res["raw_frames_per_s"] / res["render_async"]["frames_per_s"]
        _log(quiet, f"render parts nworld {nw}: {json.dumps(res)}")
        return res

    for nw in nworlds:
        out[f"nworld_{nw}"] = one(nw)
        gc.collect()
    return out


def bench_render_variants(
    model, states: np.ndarray, device: str | None, nworld: int, reps: int
) -> dict[str, Any]:
    """What the ray-cast render's time goes to: `mujoco_warp.render` alone (median of `reps`) on the render
    model and on variants of it: no segmentation, one light, the robot's mesh geoms hidden, all robot
    geoms hidden. The hidden variants change the image; they only locate the cost."""
    import mujoco
    import mujoco_warp as mjw
    import warp as wp

    from spd_data._render import (
        STATE_SPEC,
        VISUAL_GROUPS,
        RenderConfig,
        _camera_ids,
        _qpos_mocap_of,
        instance_map,
        render_model,
    )

    wp.config.quiet = True
    cfg = RenderConfig()
    inst = instance_map(model)
    robot = np.isin(inst.geom_instance, inst.ids_of_kind("robot"))
    batch = states[np.arange(nworld) % len(states)]

    def time_render(m, seg: bool = True) -> float:
        with wp.ScopedDevice(device):
            mm, d = mjw.put_model(m), mjw.make_data(m, nworld=nworld)
            qpos, mocap_pos, mocap_quat = _qpos_mocap_of(m, batch, STATE_SPEC)
            d.qpos.assign(qpos.astype(np.float32))
            if mocap_pos is not None:
                d.mocap_pos.assign(mocap_pos.astype(np.float32))
                d.mocap_quat.assign(mocap_quat.astype(np.float32))
            rc = mjw.create_render_context(
                m,
                nworld=nworld,
                cam_res=(cfg.width_px, cfg.height_px),
                render_rgb=True,
                render_depth=False,
                render_seg=seg,
                enabled_geom_groups=list(VISUAL_GROUPS),
                cam_active=_camera_ids(m, cfg.cameras),
            )
            mjw.kinematics(mm, d)
            mjw.camlight(mm, d)
            mjw.refit_bvh(mm, d, rc)
            mjw.render(mm, d, rc)
            wp.synchronize_device()
            ts = []
            for _ in range(reps):
                t0 = time.perf_counter()
                mjw.render(mm, d, rc)
                wp.synchronize_device()
                ts.append(time.perf_counter() - t0)
        return float(np.median(ts)) * 1e3 / (nworld * len(cfg.cameras))

    base = render_model(model)
    out: dict[str, Any] = {"nworld": nworld, "unit": "ms of mujoco_warp.render per frame"}
    out["baseline"] = time_render(base)
    out["no_segmentation"] = time_render(base, seg=False)
    m = render_model(model)
    m.light_active[1:] = 0
    out["one_light"] = time_render(m)
    m = render_model(model)
    m.geom_group[robot & (m.geom_type == mujoco.mjtGeom.mjGEOM_MESH)] = 5
    out["robot_meshes_hidden"] = time_render(m)
    m = render_model(model)
    m.geom_group[robot] = 5
    out["robot_hidden"] = time_render(m)
    return out


def bench_render_host(scene, sample, frames: tuple[np.ndarray, np.ndarray], seconds: float) -> dict[str, Any]:
    """The host side of `render_dataset`, per image step (one frame per camera), on this machine's CPU:
    gathering the states (the first version: HDF5 reads per state; now: one read per file), state rows ->
    qpos (`mj_setState` per state vs slicing), and compression + HDF5 writes (h5py's gzip filter per step
    vs `_FrameWriter`: zlib in threads, `write_direct_chunk`), on rendered frames cycled over an episode of
    `seconds` with an image at every step. Checks that what `_FrameWriter` stored reads back unchanged."""
    import shutil

    import h5py
    import mujoco

    from spd_data._render import STATE_SPEC, _FrameWriter, _qpos_mocap_of
    from spd_data._sim_episode import SimEpisodeWriter, read_sim_episode
    from spd_data._training_format import TrainingFormatConfig, build_training_dataset, write_images
    from spd_sim import home_qpos

    model, data = scene.model, scene.data
    tmp = Path(tempfile.mkdtemp())
    try:
        q0, home = data.qpos.copy(), home_qpos()
        phase = np.random.default_rng(0).uniform(0, 2 * np.pi, 56)
        with SimEpisodeWriter(tmp / "src" / "ep.h5", model, json.loads(sample.to_json())) as w:
            for i in range(int(seconds * 60)):
                cmd = home + 0.15 * np.sin(2 * np.pi * 0.2 * i / 60 + phase)
                w.append(10**9 + i * 16_666_667, cmd, data, (True, False))
                data.qpos[scene.qpos_adr] = cmd
                data.time += 1 / 60
                mujoco.mj_kinematics(model, data)
        data.qpos[:] = q0
        build_training_dataset(tmp / "src", tmp / "ds", TrainingFormatConfig(image_stride=1))
        ep = next((tmp / "ds" / "episodes").glob("*.h5"))
        src = read_sim_episode(tmp / "src" / "ep.h5")
        with h5py.File(ep, "r") as f:
            n = len(f["rendered"])
        rgb, masks = frames[0][np.arange(n) % len(frames[0])], frames[1][np.arange(n) % len(frames[1])]

        def per_step_us(fn, reps=3):
            ts = []
            for _ in range(reps):
                t0 = time.perf_counter()
                fn()
                ts.append(time.perf_counter() - t0)
            return float(np.median(ts)) / n * 1e6

        with h5py.File(ep, "r") as f:

            def states_per_state():
                for i in range(n):
                    tick = int(f["source_index/tick"][i * int(f.attrs["image_stride"])])
                    src.state[tick]

            def states_per_file():
                ticks = f["source_index/tick"][:][np.arange(n) * int(f.attrs["image_stride"])]
                np.asarray(src.state)[ticks]

            gather = {
                "per_state_reads": per_step_us(states_per_state),
                "one_read": per_step_us(states_per_file),
            }
        states = np.asarray(src.state)[:n]
        host = mujoco.MjData(model)

        def set_state_loop():
            q = np.zeros((n, model.nq), np.float32)
            for i, row in enumerate(states):
                mujoco.mj_setState(model, host, row, STATE_SPEC)
                q[i] = host.qpos

        to_qpos = {
            "mj_setState_loop": per_step_us(set_state_loop),
            "sliced": per_step_us(lambda: _qpos_mocap_of(model, states)),
        }

        def fresh() -> Path:
            shutil.copy(ep, tmp / "w.h5")
            return tmp / "w.h5"

        def h5py_filter():
            with h5py.File(fresh(), "r+") as f:
                for i in range(n):
                    write_images(f, i, rgb[i])
                    f["masks"][i] = masks[i]

        def frame_writer(workers):
            def fn():
                with h5py.File(fresh(), "r+") as f:
                    w = _FrameWriter([f], workers)
                    w.write(np.zeros(n, int), np.arange(n), rgb, masks)
                    w.close()

            return fn

        copy_us = per_step_us(fresh)
        write = {"h5py_gzip_filter": per_step_us(h5py_filter) - copy_us}
        for k in sorted({1, 2, os.cpu_count() or 1}):
            write[f"frame_writer_{k}_threads"] = per_step_us(frame_writer(k)) - copy_us
        with h5py.File(tmp / "w.h5") as f:
            same = bool(np.array_equal(f["images"][:], rgb) and np.array_equal(f["masks"][:], masks))
            stored = f["images"].id.get_storage_size() + f["masks"].id.get_storage_size()
        k = rgb.shape[1]
        return {
            "image_steps": n,
            "cameras": k,
            "gather_states_us_per_step": gather,
            "state_to_qpos_us_per_step": to_qpos,
            "compress_write_us_per_step": write,
            "write_frames_per_s": {name: k * 1e6 / us for name, us in write.items()},
            "frame_writer_reads_back_equal": same,
            "stored_bytes_per_frame": stored / (k * n),
            "raw_bytes_per_frame": int(rgb[0, 0].nbytes + masks[0, 0].nbytes),
            "load_average": list(os.getloadavg()),
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def build_bench_dataset(
    root: Path, scene, sample, seconds: float, frames: tuple[np.ndarray, np.ndarray], codec: str, quiet: bool
) -> Path:
    """A training dataset of one sim episode of `seconds` with every step's images filled from `frames`."""
    import json

    import h5py
    import mujoco

    from spd_data._render import instance_map
    from spd_data._sim_episode import SimEpisodeWriter
    from spd_data._training_format import (
        TrainingFormatConfig,
        build_training_dataset,
        rebuild_index,
        write_images,
    )
    from spd_sim import home_qpos

    model, data = scene.model, scene.data
    adr = scene.qpos_adr
    src = root / "src"
    n_ticks = int(seconds * 60)
    rng = np.random.default_rng(0)
    home = home_qpos()
    with SimEpisodeWriter(src / "bench.h5", model, json.loads(sample.to_json())) as w:
        for i in range(n_ticks):
            cmd = home + 0.1 * np.sin(2 * np.pi * 0.2 * i / 60 + rng.uniform(0, 0.01, 56))
            w.append(10**9 + i * 16_666_667, cmd, data, (i // 300 % 2 == 0, False))
            data.qpos[adr] = cmd  # kinematic playback: the bench measures data handling, not physics
            data.time += 1 / 60
            mujoco.mj_kinematics(model, data)
    ds = root / "ds"
    build_training_dataset(src, ds, TrainingFormatConfig(image_stride=1, image_codec=codec))
    rgb, masks = frames
    files = sorted((ds / "episodes").glob("*.h5"))
    for p in files:
        with h5py.File(p, "r+") as f:
            n = f["images"].shape[0]
            for i in range(n):
                write_images(f, i, rgb[i % len(rgb)])
                f["masks"][i] = masks[i % len(masks)]
            f["rendered"][:] = True
            f.attrs["instances_json"] = json.dumps(instance_map(model).to_json())
    rebuild_index(ds)
    _log(quiet, f"bench dataset ({codec}): {len(files)} training episode(s) from {n_ticks} ticks")
    return ds


def bench_render_dataset(
    root: Path,
    scene,
    sample,
    episodes: int,
    seconds: float,
    backend: str,
    nworlds: list[int],
    device_sets: list[list[str]],
    quiet: bool,
    image_stride: int = 8,
    workers: list[int] | None = None,
    references: tuple[bool, ...] = (True,),
) -> dict[str, Any]:
    """`render_dataset` end to end (model rebuild from the task sample, batches across episodes, device
    render, compression, HDF5 writes) on `episodes` recorded episodes of `seconds` each, images every
    `image_stride`-th step; each run on a fresh copy of the unrendered dataset. One device: in this process,
    once per `nworlds` x `workers` (compression threads); several: `render_dataset_sharded` (one process
    per device), on the first device alone and then on all (scaling efficiency)."""
    import shutil

    import mujoco

    from spd_data._render import render_dataset, render_dataset_sharded
    from spd_data._sim_episode import SimEpisodeWriter
    from spd_data._training_format import TrainingFormatConfig, build_training_dataset
    from spd_sim import home_qpos

    model, data = scene.model, scene.data
    adr = scene.qpos_adr
    q0 = data.qpos.copy()
    src = root / "src"
    n_ticks = int(seconds * 60)
    home = home_qpos()
    for e in range(episodes):
        rng = np.random.default_rng(e)
        data.qpos[:] = q0
        with SimEpisodeWriter(src / f"ep{e:03d}.h5", model, json.loads(sample.to_json())) as w:
            phase = rng.uniform(0, 2 * np.pi, 56)
            for i in range(n_ticks):
                cmd = home + 0.15 * np.sin(2 * np.pi * 0.2 * i / 60 + phase)
                w.append(10**9 + i * 16_666_667, cmd, data, (True, False))
                data.qpos[adr] = cmd
                data.time += 1 / 60
                mujoco.mj_kinematics(model, data)
    clean = root / "ds_clean"
    build_training_dataset(src, clean, TrainingFormatConfig(image_stride=image_stride))
    out: dict[str, Any] = {
        "episodes": episodes,
        "seconds_per_episode": seconds,
        "image_stride": image_stride,
        "backend": backend,
        "runs": [],
        "includes": "scene rebuild, renderer setup (kernels cached), render, compression, HDF5 writes",
    }

    def one(label: str, fn) -> dict[str, Any]:
        ds = root / "ds"
        if ds.exists():
            shutil.rmtree(ds)
        shutil.copytree(clean, ds)
        t0 = time.perf_counter()
        frames = fn(ds) * 3
        wall = time.perf_counter() - t0
        on_disk = sum(f.stat().st_size for f in (ds / "episodes").glob("*.h5"))
        row = {
            "frames": frames,
            "wall_s": wall,
            "frames_per_s": frames / wall,
            "bytes_per_frame": on_disk / frames,
        }
        _log(quiet, f"render_dataset {label}: {frames / wall:.1f} frames/s ({frames} frames, {wall:.1f} s)")
        return row

    if len(device_sets) == 1 and len(device_sets[0]) == 1:
        device = device_sets[0][0]
        for ref in references:
            for nw in nworlds:
                for wk in workers or [os.cpu_count() or 1]:
                    path = "reference" if ref else "fused"
                    row = one(
                        f"{device} {path} nworld {nw} workers {wk}",
                        lambda ds, nw=nw, wk=wk, ref=ref: render_dataset(
                            ds,
                            backend=backend,
                            nworld=nw,
                            device=device,
                            progress=False,
                            workers=wk,
                            reference=ref,
                        ),
                    )
                    out["runs"].append({"device": device, "path": path, "nworld": nw, "workers": wk, **row})
        return out
    for devices in device_sets:
        row = one(
            f"on {devices}",
            lambda ds, devices=devices: render_dataset_sharded(
                ds, devices, backend=backend, nworld=nworlds[0]
            ),
        )
        out["runs"].append({"devices": devices, "nworld": nworlds[0], **row})
    if len(device_sets) > 1:
        one_dev, many = out["runs"][0], out["runs"][-1]
        n = len(device_sets[-1]) / len(device_sets[0])
        out["scaling_efficiency"] = many["frames_per_s"] / (n * one_dev["frames_per_s"])
    return out


def bench_storage(ds: Path) -> dict[str, Any]:
    import h5py

    sizes = {"images": 0, "masks": 0, "lowdim": 0}
    raw = {"images": 0, "masks": 0}
    steps = 0
    for p in sorted((ds / "episodes").glob("*.h5")):
        with h5py.File(p, "r") as f:
            steps += f["t_ns"].shape[0]
            for name in f:
                obj = f[name]
                if not isinstance(obj, h5py.Dataset):
                    continue
                key = name if name in ("images", "masks") else "lowdim"
                if h5py.check_vlen_dtype(obj.dtype) is not None:  # JPEG bytes live in the global heap
                    sizes[key] += sum(int(x.size) for row in obj[:] for x in row)
                else:
                    sizes[key] += obj.id.get_storage_size()
                if name == "images":
                    raw[name] += obj.shape[0] * obj.shape[1] * 168 * 224 * 3
                elif name == "masks":
                    raw[name] += obj.size * obj.dtype.itemsize
    hours = steps / 30 / 3600
    per_h = {k: v / hours for k, v in sizes.items()}
    total_h = sum(per_h.values())
    stride8_h = per_h["lowdim"] + (per_h["images"] + per_h["masks"]) / 8
    return {
        "steps": steps,
        "bytes_per_hour": {k: round(v) for k, v in per_h.items()},
        "bytes_per_hour_total": round(total_h),
        "bytes_per_hour_total_image_stride_8": round(stride8_h),
        "image_compression_ratio": raw["images"] / max(sizes["images"], 1),
        "mask_compression_ratio": raw["masks"] / max(sizes["masks"], 1),
        "published_75h_tb_image_stride_1": total_h * HOURS_PUBLISHED / 1e12,
        "published_75h_tb_image_stride_8": stride8_h * HOURS_PUBLISHED / 1e12,
        "published_75h_steps": STEPS_PUBLISHED,
        "published_75h_camera_frames": FRAMES_PUBLISHED,
        "note": "sim renders of the robot-and-Jenga scene; real camera frames compress less under gzip",
    }


def bench_loader(
    ds: Path, batches: int, train_batch: int, workers_list: list[int], quiet: bool
) -> dict[str, Any]:
    import torch

    from spd_data._loader import LoaderConfig, WindowDataset, make_loader

    out: dict[str, Any] = {"window_steps": 256, "batch_size": 8, "images_per_sample": 32 * 3}
    # in-process per-sample latency
    wds = WindowDataset(ds, LoaderConfig())
    draws = [(0, int(s)) for s in np.random.default_rng(0).choice(wds.starts(0), 20)]
    t_sample = []
    for d in draws:
        t0 = time.perf_counter()
        wds[d]
        t_sample.append((time.perf_counter() - t0) * 1e3)
    out["sample_ms_in_process"] = _pct(t_sample)
    for workers in workers_list:
        cfg = LoaderConfig(
            batch_size=8, num_workers=workers, samples_per_epoch=8 * (batches + 2), seed=workers
        )
        loader = make_loader(ds, cfg)
        it = iter(loader)
        next(it)
        next(it)  # warm-up: workers started, first files open
        times = []
        t_all = time.perf_counter()
        for _ in range(batches):
            t0 = time.perf_counter()
            b = next(it)
            times.append((time.perf_counter() - t0) * 1e3)
        dt = time.perf_counter() - t_all
        out[f"samples_per_s_{workers}_workers"] = batches * 8 / dt
        out[f"batch_ms_{workers}_workers"] = _pct(times)
        del it, loader
        _log(quiet, f"loader {workers} workers: {batches * 8 / dt:.1f} samples/s")
        if workers == workers_list[-1]:
            out["batch_pinned"] = bool(b["images"].is_pinned()) if torch.cuda.is_available() else None
    assert b["images"].dtype == torch.uint8
    base = workers_list[0]
    for w in workers_list[1:]:
        out[f"ratio_{w}_workers_vs_{base}"] = (
            out[f"samples_per_s_{w}_workers"] / out[f"samples_per_s_{base}_workers"]
        )
    out["train_batch"] = train_batch
    for w in workers_list:
        out[f"train_steps_per_s_sustained_{w}_workers"] = out[f"samples_per_s_{w}_workers"] / train_batch
    out["cpu_cores"] = os.cpu_count()
    return out


PUBLISHED_BATCH = 64
"""spd-policy's published global batch size (`TrainConfig.batch_size`)."""


def _device_name(device) -> str:
    import torch

    if device.type == "cuda":
        return f"{torch.cuda.get_device_name(device)} ({device})"
    return f"cpu: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch threads {torch.get_num_threads()}"


def _timed_ms(fn, device, reps: int) -> list[float]:
    """Wall times of `fn()` [ms] on `device` (CUDA events in the current stream, else perf_counter)."""
    import torch

    out = []
    for _ in range(reps):
        if device.type == "cuda":
            start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
            start.record()
            fn()
            end.record()
            end.synchronize()
            out.append(float(start.elapsed_time(end)))
        else:
            t0 = time.perf_counter()
            fn()
            out.append((time.perf_counter() - t0) * 1e3)
    return out


def bench_augment(
    frames: tuple[np.ndarray, np.ndarray],
    instance_kinds: list[str],
    device_name: str | None,
    batch_size: int | None,
    reps: int,
    train_config: str,
    quiet: bool,
) -> dict[str, Any]:
    """Augmentation cost per training batch on the training device, beside one training step there."""
    import torch

    from spd_data._augment import KIND_CODES, augment_batch
    from spd_data._loader import MAX_INSTANCES

    device = torch.device(device_name or ("cuda" if torch.cuda.is_available() else "cpu"))
    b = batch_size or (PUBLISHED_BATCH if device.type == "cuda" else 8)
    rgb, masks = frames  # (N, K, H, W, 3), (N, K, H, W)
    s_steps, (n, k, h, w) = 32, masks.shape
    pick = np.arange(b * s_steps) % n
    images = torch.from_numpy(rgb[pick].reshape(b, s_steps, k, h, w, 3)).permute(0, 1, 2, 5, 3, 4)
    kinds = torch.zeros(b, MAX_INSTANCES, dtype=torch.int8)
    for j, kind in enumerate(instance_kinds[:MAX_INSTANCES]):
        kinds[:, j] = KIND_CODES[kind]
    batch = {
        "images": images.contiguous().to(device),
        "masks": torch.from_numpy(masks[pick].reshape(b, s_steps, k, h, w)).to(device),
        "instance_kinds": kinds.to(device),
        "has_masks": torch.ones(b, dtype=torch.bool, device=device),
    }
    for key in ("proprio", "prev_action", "actions"):
        batch[key] = torch.randn(b, 256, 56, device=device)
    gen = torch.Generator(device=device).manual_seed(0)
    out: dict[str, Any] = {
        "device": _device_name(device),
        "batch_size": b,
        "image_steps": s_steps,
        "cameras": k,
        "image_hw": [h, w],
        "images_per_batch": b * s_steps * k,
    }
    for label, probs in (
        ("default_p0.5", {"tint": 0.5, "background": 0.5, "mirror": 0.5}),
        ("all_p1", {"tint": 1.0, "background": 1.0, "mirror": 1.0}),
    ):
        run = functools.partial(augment_batch, batch, gen, probs)
        _timed_ms(run, device, 1)  # warm-up (kernels, allocator)
        t = _timed_ms(run, device, reps)
        out[f"batch_ms_{label}"] = _pct(t)
        if b != PUBLISHED_BATCH:
            out[f"batch_ms_{label}_scaled_to_64"] = _pct(t)["p50"] * PUBLISHED_BATCH / b
        _log(quiet, f"augment {label}: {_pct(t)['p50']:.1f} ms per batch of {b} on {out['device']}")
    batch.clear()  # free the device memory before the training step
    try:
        out["train_step"] = _bench_train_step(device, b, train_config, reps, quiet)
    except ImportError as e:
        out["train_step"] = {"skipped": f"spd-policy is not installed ({e})"}
    step = out["train_step"].get("step_ms", {}).get("p50")
    if step:
        out["augment_share_of_step_default"] = out["batch_ms_default_p0.5"]["p50"] / step
        out["augment_share_of_step_all"] = out["batch_ms_all_p1"]["p50"] / step
    return out


def _bench_train_step(device, batch_size: int, which: str, reps: int, quiet: bool) -> dict[str, Any]:
    """One training step of spd-policy's trainer (synthetic batches of the same size) on `device` [ms]."""
    import torch

    from spd_policy import PolicyConfig, TrainConfig, Trainer

    if which == "auto":
        which = "published" if device.type == "cuda" else "small"
    model = PolicyConfig() if which == "published" else PolicyConfig.small()
    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(
            run_dir=tmp,
            steps=10**9,
            batch_size=batch_size,
            device=str(device),
            quiet=True,
            model=model,
            resume=False,
        )
        trainer = Trainer(cfg)
        for _ in range(2):  # warm-up (compile, allocator)
            trainer.train_step()
        times = _timed_ms(trainer.train_step, device, max(2, min(reps, 5)))
        del trainer
        if device.type == "cuda":
            torch.cuda.empty_cache()
    res = {"config": which, "batch_size": batch_size, "step_ms": _pct(times)}
    _log(quiet, f"train step ({which}, batch {batch_size}): {res['step_ms']['p50']:.0f} ms")
    return res


@contextlib.contextmanager
def _stdout_to_stderr():
    """Send everything written to fd 1 (Warp's and OpenGL's chatter too) to stderr while measuring, so that
    stdout carries only the JSON object."""
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)
    try:
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


def run(argv: list[str]) -> dict[str, Any]:
    with _stdout_to_stderr():
        return _run(argv)


def _run(argv: list[str]) -> dict[str, Any]:
    p = argparse.ArgumentParser(prog="spd bench data")
    p.add_argument("--quiet", "--json", action="store_true", help="no progress on stderr (--json: same)")
    p.add_argument("--scene-task", default="jenga_tower", help="spd-sim task whose scene is rendered")
    p.add_argument("--render-states", type=int, default=12, help="states rendered on the CPU")
    p.add_argument("--render-backend", choices=("cpu", "warp", "both"), default="both")
    p.add_argument("--warp-device", default=None, help="Warp device (default: Warp's default)")
    p.add_argument("--nworld", type=int, default=16, help="worlds per Warp batch")
    p.add_argument("--warp-batches", type=int, default=5)
    p.add_argument("--seconds", type=float, default=60.0, help="length of the bench episode [s]")
    p.add_argument("--batches", type=int, default=10, help="loader batches timed")
    p.add_argument("--train-batch", type=int, default=64, help="samples a training step consumes")
    p.add_argument("--skip-loader", action="store_true")
    p.add_argument("--codecs", default="gzip,jpeg", help="image codecs of the storage/loader parts")
    p.add_argument("--workers", default="0,2", help="loader worker counts timed (the first is the baseline)")
    p.add_argument("--workdir", default=None)
    p.add_argument(
        "--dataset-episodes",
        type=int,
        default=0,
        help="render_dataset end to end on this many episodes (0: skip)",
    )
    p.add_argument("--dataset-seconds", type=float, default=30.0, help="length of each of those episodes [s]")
    p.add_argument("--dataset-stride", type=int, default=8, help="image every this many training steps")
    p.add_argument(
        "--dataset-nworld", default=None, help="comma-separated worlds per batch (default: --nworld)"
    )
    p.add_argument(
        "--dataset-workers", default=None, help="comma-separated compression thread counts (default: cores)"
    )
    p.add_argument(
        "--render-parts",
        default=None,
        metavar="NWORLDS",
        help="comma-separated nworld values: time each raw MuJoCo Warp call and the renderer's paths",
    )
    p.add_argument("--parts-reps", type=int, default=8, help="repetitions of each timed part (median)")
    p.add_argument("--skip-augment", action="store_true", help="skip the augmentation part")
    p.add_argument(
        "--aug-device", default=None, help="device of the augmentation part (default: cuda, else cpu)"
    )
    p.add_argument(
        "--aug-batch",
        type=int,
        default=None,
        help="samples per augmented batch (default: 64 on CUDA, 8 on CPU)",
    )
    p.add_argument("--aug-reps", type=int, default=5, help="timed augmentation batches (median)")
    p.add_argument(
        "--aug-train-config",
        choices=("auto", "published", "small"),
        default="auto",
        help="model of the training step timed beside it (auto: published on CUDA, small on CPU)",
    )
    p.add_argument("--out", default=None, help="also write the JSON object here, rewritten after every part")
    p.add_argument(
        "--dataset-paths",
        default="reference,fused",
        help="Warp renderer paths render_dataset is timed with (comma-separated: reference, fused)",
    )
    p.add_argument(
        "--render-variants",
        type=int,
        default=0,
        metavar="NWORLD",
        help="time mujoco_warp.render alone on variants of the scene (no segmentation, one light, robot "
        "meshes hidden, robot hidden) at this nworld (0: skip)",
    )
    p.add_argument(
        "--host-parts",
        action="store_true",
        help="time render_dataset's host side (state reads, state -> qpos, compression + writes) here",
    )
    p.add_argument(
        "--dataset-devices",
        default=None,
        help="comma-separated devices for render_dataset (default: the --warp-device, or cpu); with several, "
        "it runs on the first alone and then on all (scaling efficiency)",
    )
    a = p.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    result: dict[str, Any] = {
        "machine": {
            "cpu_cores": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
        },
        "scene_task": a.scene_task,
    }

    def save() -> None:
        if a.out:
            Path(a.out).write_text(json.dumps(result, indent=2))

    scene, sample = _scene(a.scene_task)
    result["scene"] = {"nq": scene.model.nq, "ngeom": scene.model.ngeom, "nbody": scene.model.nbody}
    states = _states(scene.model, scene.data, a.render_states)
    frames = None
    if a.render_backend in ("cpu", "both"):
        result["render_cpu"], frames = bench_render_cpu(scene.model, states, a.quiet)
    if a.render_backend in ("warp", "both"):
        try:
            result["render_warp"], warp_frames = bench_render_warp(
                scene.model, states, a.nworld, a.warp_device, a.warp_batches, a.quiet
            )
            frames = frames if frames is not None else warp_frames
            if "render_cpu" in result:
                result["render_warp"]["ratio_vs_cpu"] = (
                    result["render_warp"]["frames_per_s"] / result["render_cpu"]["frames_per_s"]
                )
        except ImportError as e:
            result["render_warp"] = {"skipped": str(e)}
        save()
    if a.render_parts:
        nworlds = [int(x) for x in a.render_parts.split(",")]
        result["render_parts"] = bench_render_parts(
            scene.model, states, nworlds, a.warp_device, a.parts_reps, a.quiet
        )
        save()
    if a.render_variants > 0:
        result["render_variants"] = bench_render_variants(
            scene.model, states, a.warp_device, a.render_variants, max(3, a.parts_reps // 2)
        )
        _log(a.quiet, f"render variants: {json.dumps(result['render_variants'])}")
        save()
    if a.host_parts and frames is not None:
        result["render_host"] = bench_render_host(scene, sample, frames, min(a.dataset_seconds, 10.0))
        save()
    if a.dataset_episodes > 0:
        backend = "cpu" if a.render_backend == "cpu" else "warp"
        devices = (a.dataset_devices or a.warp_device or "cpu").split(",")
        sets = [devices[:1], devices] if len(devices) > 1 else [devices]
        nworlds = [int(x) for x in (a.dataset_nworld or str(a.nworld)).split(",")]
        workers = [int(x) for x in a.dataset_workers.split(",")] if a.dataset_workers else None
        with tempfile.TemporaryDirectory(dir=a.workdir) as tmp:
            result["render_dataset"] = bench_render_dataset(
                Path(tmp),
                scene,
                sample,
                a.dataset_episodes,
                a.dataset_seconds,
                backend,
                nworlds,
                sets,
                a.quiet,
                image_stride=a.dataset_stride,
                workers=workers,
                references=tuple(x == "reference" for x in a.dataset_paths.split(","))
                if backend == "warp"
                else (True,),
            )
        save()
    if not a.skip_augment:
        if frames is None:
            from spd_data._render import CpuRenderer

            r = CpuRenderer(scene.model)
            frames = r.render_batch(states)
            r.close()
        from spd_data._render import instance_map

        kinds = list(instance_map(scene.model).kinds)
        result["augment"] = bench_augment(
            frames, kinds, a.aug_device, a.aug_batch, a.aug_reps, a.aug_train_config, a.quiet
        )
        save()
    if not a.skip_loader:
        for codec in a.codecs.split(","):
            with tempfile.TemporaryDirectory(dir=a.workdir) as tmp:
                ds = build_bench_dataset(Path(tmp), scene, sample, a.seconds, frames, codec, a.quiet)
                result[f"storage_{codec}"] = bench_storage(ds)
                workers = [int(w) for w in a.workers.split(",")]
                result[f"loader_{codec}"] = bench_loader(ds, a.batches, a.train_batch, workers, a.quiet)
                save()
    return result


def main() -> int:
    import json

    print(json.dumps(run(sys.argv[1:]), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
