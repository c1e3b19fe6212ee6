import importlib.util

import mujoco
import numpy as np
import pytest

from spd_data._render import CpuRenderer, instance_map, render_model
from spd_sim import CAMERA_NAMES


def _state(model, qpos=None):
    import spd_sim

    d = mujoco.MjData(model)
    d.qpos[spd_sim.joint_qpos_adr(model)] = spd_sim.home_qpos() if qpos is None else qpos
    mujoco.mj_forward(model, d)
    s = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(model, d, s, mujoco.mjtState.mjSTATE_INTEGRATION)
    return s


def test_render_model_shows_collision_geoms_of_bodies_without_visuals_and_disables_noslip(robot):
    assert set(robot.geom_group.tolist()) == {3}  # the offline stand-ins: collision geoms only
    m = render_model(robot)
    assert set(m.geom_group.tolist()) == {2} and m.opt.noslip_iterations == 0
    assert robot.opt.noslip_iterations == 1  # the original is untouched


def test_instance_map_gives_static_robot_and_object_instances(object_scene):
    inst = instance_map(object_scene)
    assert inst.names[0] == "background"
    assert sorted(k for k in inst.kinds if k != "background") == ["object", "robot", "robot", "static"]
    assert inst.names[inst.kinds.index("static")] == "table"
    assert inst.names[inst.kinds.index("object")] == "box"


def test_cpu_renderer_gives_224x168_rgb_and_masks_for_the_three_cameras(object_scene):
    model = object_scene
    r = CpuRenderer(model)
    rgb, masks = r.render_batch(_state(model)[None])
    r.close()
    assert rgb.shape == (1, 3, 168, 224, 3) and rgb.dtype == np.uint8
    assert masks.shape == (1, 3, 168, 224) and masks.dtype == np.int16
    inst = instance_map(model)
    top = set(np.unique(masks[0, CAMERA_NAMES.index("top")]).tolist())
    assert {inst.names.index("table"), inst.names.index("box")} <= top
    # pixels of the box are blue-ish, of the table orange-ish: the mask lines up with the image
    box = masks[0, 0] == inst.names.index("box")
    assert rgb[0, 0][box].mean(0)[2] > rgb[0, 0][box].mean(0)[0]
    table = masks[0, 0] == inst.names.index("table")
    assert rgb[0, 0][table].mean(0)[0] > rgb[0, 0][table].mean(0)[2]


needs_warp = pytest.mark.skipif(
    importlib.util.find_spec("mujoco_warp") is None, reason="needs the render extra (mujoco-warp)"
)


@needs_warp
def test_warp_pack_kernel_matches_the_host_conversion():
    """The on-device conversion equals the numpy one it replaced (uint8 rounding, geom -> instance lut)."""
    import warp as wp

    from spd_data._render import InstanceMap, geom_ids_to_instances
    from spd_data._warp_kernels import pack_camera

    rng = np.random.default_rng(0)
    n, h, w, ngeom = 2, 5, 7, 6
    rgb_f = rng.uniform(-0.1, 1.1, (n, h, w, 3)).astype(np.float32)
    rgb_f[0, 0, 0] = [0.5 / 255, 254.5 / 255, 1.0]  # rounding edges
    seg = np.stack([rng.integers(-1, ngeom, (n, h, w)), rng.choice([5, 5, 1], (n, h, w))], -1).astype(
        np.int32
    )
    instances = InstanceMap(rng.integers(1, 4, ngeom).astype(np.int16), (), ())
    lut = np.concatenate([[0], instances.geom_instance]).astype(np.int16)
    out_rgb = wp.zeros((n, h, w, 3), dtype=wp.uint8, device="cpu")
    out_mask = wp.zeros((n, h, w), dtype=wp.int16, device="cpu")
    wp.launch(
        pack_camera,
        dim=(n, h, w),
        inputs=[
            wp.array(rgb_f, dtype=wp.vec3f, device="cpu"),
            wp.array(seg, dtype=wp.vec2i, device="cpu"),
            wp.array(lut, dtype=wp.int16, device="cpu"),
            5,
        ],
        outputs=[out_rgb, out_mask],
        device="cpu",
    )
    np.testing.assert_array_equal(out_rgb.numpy(), np.clip(rgb_f * 255.0 + 0.5, 0, 255).astype(np.uint8))
    geom = np.where(seg[..., 1] == 5, seg[..., 0], -1)
    np.testing.assert_array_equal(out_mask.numpy(), geom_ids_to_instances(geom, instances))


@needs_warp
@pytest.mark.slow
def test_warp_batch_renderer_agrees_with_the_cpu_renderer_on_masks(object_scene):
    from spd_data._render import WarpBatchRenderer

    model = object_scene
    import spd_sim

    states = np.stack(
        [_state(model), _state(model, spd_sim.joints.clip_to_limits(spd_sim.home_qpos() + 0.2))]
    )
    cpu = CpuRenderer(model)
    rgb_c, masks_c = cpu.render_batch(states)
    w = WarpBatchRenderer(model, nworld=2, device="cpu")
    rgb_w, masks_w = w.render_batch(states)
    assert rgb_w.shape == rgb_c.shape
    # ray casting and rasterisation differ only on silhouette pixels
    assert (masks_w == masks_c).mean() > 0.99


@needs_warp
def test_pack_frames_kernel_matches_the_unpacking_it_replaced():
    """All cameras in one launch from the render context's packed buffers equal the per-camera path."""
    import warp as wp

    from spd_data._render import InstanceMap, geom_ids_to_instances
    from spd_data._warp_kernels import pack_frames

    rng = np.random.default_rng(1)
    n, k, h, w, ngeom = 2, 3, 10, 13, 6
    p = h * w
    byte = rng.integers(0, 256, (n, k * p, 3))
    byte[0, :256] = np.arange(256)[:, None]  # every channel value once
    packed = (byte[..., 0] << 16 | byte[..., 1] << 8 | byte[..., 2] | 0xFF << 24).astype(np.uint32)
    seg = np.stack([rng.integers(-1, ngeom, (n, k * p)), rng.choice([5, 5, 1], (n, k * p))], -1)
    seg = seg.astype(np.int32)
    adr = np.arange(k) * p
    instances = InstanceMap(rng.integers(1, 4, ngeom).astype(np.int16), (), ())
    lut = np.concatenate([[0], instances.geom_instance]).astype(np.int16)
    out_rgb = wp.zeros((n, k, p * 3), dtype=wp.uint8, device="cpu")
    out_mask = wp.zeros((n, k, p), dtype=wp.int16, device="cpu")
    wp.launch(
        pack_frames,
        dim=(n, k, p),
        inputs=[
            wp.array(packed, dtype=wp.uint32, device="cpu"),
            wp.array(seg, dtype=wp.vec2i, device="cpu"),
            wp.array(adr, dtype=int, device="cpu"),
            wp.array(adr, dtype=int, device="cpu"),
            wp.array(lut, dtype=wp.int16, device="cpu"),
            5,
        ],
        outputs=[out_rgb, out_mask],
        device="cpu",
    )
    # mujoco_warp.get_rgb's float (value / 255) through pack_camera's rounding gives the byte back
    as_float = (byte.astype(np.float32) * np.float32(1.0 / 255.0)).reshape(n, k, p, 3)
    want = np.clip(as_float * 255.0 + 0.5, 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(out_rgb.numpy().reshape(n, k, p, 3), want)
    geom = np.where(seg[..., 1] == 5, seg[..., 0], -1).reshape(n, k, p)
    np.testing.assert_array_equal(out_mask.numpy(), geom_ids_to_instances(geom, instances))


def _states_of(model, n, seed=0):
    import spd_sim

    rng = np.random.default_rng(seed)
    return np.stack(
        [
            _state(model, spd_sim.joints.clip_to_limits(spd_sim.home_qpos() + rng.normal(0, 0.2, 56)))
            for _ in range(n)
        ]
    )


def _fast_and_reference_agree(model, device):
    from spd_data._render import WarpBatchRenderer

    states = _states_of(model, 3)
    r = WarpBatchRenderer(model, nworld=4, device=device, reference=True)
    rgb_ref, masks_ref = r.render_batch(states)
    r.reference = False  # the same worlds and buffers, the default path
    rgb, masks = r.render_batch(states)
    np.testing.assert_array_equal(rgb, rgb_ref)
    np.testing.assert_array_equal(masks, masks_ref)
    assert rgb.max() > 0 and len(np.unique(masks)) > 2
    # queued batches of other sizes come back in order from their own host buffers
    first, second = r.render_async(states[:2]), r.render_async(states[1:])
    (rgb1, masks1), (rgb2, masks2) = first.wait(), second.wait()
    np.testing.assert_array_equal(rgb1, rgb_ref[:2])
    np.testing.assert_array_equal(masks1, masks_ref[:2])
    np.testing.assert_array_equal(masks2, masks_ref[1:])
    assert rgb2.shape == (2, 3, 168, 224, 3)


@needs_warp
@pytest.mark.slow
def test_warp_renderer_default_path_equals_the_reference_path_on_warp_cpu(object_scene):
    _fast_and_reference_agree(object_scene, "cpu")


def _warp_cuda() -> bool:
    if importlib.util.find_spec("mujoco_warp") is None:
        return False
    import warp as wp

    wp.config.quiet = True
    return wp.get_cuda_device_count() > 0


@pytest.mark.gpu
@needs_warp
@pytest.mark.skipif(not _warp_cuda(), reason="needs a CUDA device visible to Warp")
def test_warp_renderer_default_path_equals_the_reference_path_on_the_gpu(object_scene):
    _fast_and_reference_agree(object_scene, "cuda:0")


def test_state_rows_give_the_qpos_and_mocap_that_mj_setstate_gives(object_scene):
    from spd_data._render import _qpos_mocap_of

    model = object_scene
    states = _states_of(model, 4, seed=3)
    qpos, mocap_pos, mocap_quat = _qpos_mocap_of(model, states)
    d = mujoco.MjData(model)
    for i, s in enumerate(states):
        mujoco.mj_setState(model, d, s, mujoco.mjtState.mjSTATE_INTEGRATION)
        np.testing.assert_array_equal(qpos[i], d.qpos)
        if model.nmocap:
            np.testing.assert_array_equal(mocap_pos[i], d.mocap_pos)
            np.testing.assert_array_equal(mocap_quat[i], d.mocap_quat)


@pytest.mark.parametrize("codec", ["gzip", "raw", "jpeg"])
def test_frame_writer_stores_what_plain_hdf5_writes_would(tmp_path, codec):
    """Chunks compressed in threads and written directly read back as `write_images` + plain mask writes
    would have stored them (JPEG: `write_images` itself); untouched steps stay empty."""
    import h5py

    from spd_data._render import _FrameWriter
    from spd_data._training_format import TrainingFormatConfig, create_image_store, read_images, write_images

    if codec == "jpeg" and importlib.util.find_spec("cv2") is None:
        pytest.skip("JPEG storage needs OpenCV (opencv-python-headless: the spd-data[jpeg] extra)")
    rng = np.random.default_rng(0)
    n, k, h, w = 5, 3, 168, 224
    rgb = rng.integers(0, 256, (3, k, h, w, 3), dtype=np.uint8)
    masks = rng.integers(0, 9, (3, k, h, w)).astype(np.int16)

    def episode(name):
        f = h5py.File(tmp_path / f"{name}.h5", "w")
        create_image_store(f, n, k, TrainingFormatConfig(image_codec=codec))
        f.create_dataset("masks", shape=(n, k, h, w), dtype=np.int16, chunks=(1, k, h, w), compression="gzip")
        f.create_dataset("rendered", data=np.zeros(n, bool), maxshape=(n,))
        return f

    files, plain = [episode("a"), episode("b")], [episode("ref_a"), episode("ref_b")]
    ns, steps = np.array([0, 1, 0]), np.array([4, 0, 2])
    writer = _FrameWriter(files, workers=2)
    writer.write(ns, steps, rgb, masks)
    writer.close()
    for j, (n_file, i) in enumerate(zip(ns, steps)):
        write_images(plain[n_file], int(i), rgb[j])
        plain[n_file]["masks"][i] = masks[j]
    assert files[0]["rendered"][:].tolist() == [False, False, True, False, True]
    assert files[1]["rendered"][:].tolist() == [True, False, False, False, False]
    for f, ref in zip(files, plain):
        np.testing.assert_array_equal(f["masks"][:], ref["masks"][:])
        if codec != "jpeg":  # every step, the empty ones too (an empty JPEG slot does not decode)
            for i in range(n):
                np.testing.assert_array_equal(read_images(f, i), read_images(ref, i))
    for n_file, i in zip(ns, steps):
        np.testing.assert_array_equal(read_images(files[n_file], int(i)), read_images(plain[n_file], int(i)))
    if codec != "jpeg":
        np.testing.assert_array_equal(read_images(files[0], 4), rgb[0])
    for f in files + plain:
        f.close()
