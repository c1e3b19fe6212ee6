"""The CPU renderer's masks come from a renderer without a multisample buffer.

Regression (device run, 16 processes, NVIDIA EGL): `render_dataset` of the cups scenes (300 geoms) died with
"index 327 is out of bounds for axis 0 with size 301" inside `mujoco.Renderer.render`: the multisample
resolve averaged the id colours of geoms meeting at an edge, and an averaged colour decoded to segment id
327 of a 300-geom scene. Reproduced on an H100 (NVIDIA EGL, mujoco 4.0.1, cups_pyramid seed 0's first
state, three cameras): the model's 4 offscreen samples gave 9 pixels with id colours of no geom and that
IndexError (ids 327 and 328, size 301); `segmentation_model` (0 samples) gave none. Mesa's llvmpipe (this box) does not blend id colours, so the blending itself is not
reproduced here: the tests check that the mask renderer has no multisample buffer whatever the model asks,
that its masks are those of a plain single-sample render, and that an undecodable id colour is reported as
a `RenderError` naming the camera.
"""

import mujoco
import numpy as np
import pytest

from spd_data._errors import RenderError
from spd_data._render import CpuRenderer, RenderConfig, instance_map, segmentation_model

N_BOXES = 300  # ids past 255: an averaged id colour carries into the second byte


def _many_geoms(offsamples: int) -> mujoco.MjModel:
    """300 small boxes in a 20 x 15 grid under a camera "top" (segment ids past one byte)."""
    boxes = "\n".join(
        f'<body name="b{i}" pos="{(i % 20 - 9.5) * 0.03:.3f} {(i // 20 - 7) * 0.03:.3f} 0.01">'
        f'<geom type="box" size="0.012 0.012 0.01" rgba="{(i % 7) / 7:.2f} 0.5 {(i % 5) / 5:.2f} 1"/></body>'
        for i in range(N_BOXES)
    )
    xml = f"""<mujoco><visual><quality offsamples="{offsamples}"/></visual><worldbody>
      <geom name="floor" type="plane" size="1 1 0.1" rgba="0.3 0.3 0.3 1"/>
      <camera name="top" pos="0 0 0.9" xyaxes="1 0 0 0 1 0" fovy="50"/>
      {boxes}</worldbody></mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def _state(model: mujoco.MjModel) -> np.ndarray:
    d = mujoco.MjData(model)
    mujoco.mj_forward(model, d)
    s = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(model, d, s, mujoco.mjtState.mjSTATE_INTEGRATION)
    return s


TOP = RenderConfig(cameras=("top",))


def test_segmentation_model_has_no_multisampling_and_leaves_the_model_as_it_is():
    model = _many_geoms(offsamples=8)
    seg = segmentation_model(model)
    assert seg.vis.quality.offsamples == 0
    assert model.vis.quality.offsamples == 8
    assert seg.ngeom == model.ngeom == N_BOXES + 1


@pytest.mark.parametrize("offsamples", [4, 16])
def test_cpu_renderer_masks_come_from_a_single_sample_buffer(offsamples):
    model = _many_geoms(offsamples)
    r = CpuRenderer(model, TOP)
    try:
        # the images keep the model's antialiasing; the masks' buffer has none (before the fix one
        # renderer, with the model's multisample buffer, drew both)
        assert r._renderer._mjr_context.offSamples > 0  # the driver may grant fewer samples (llvmpipe: 4)
        assert r._seg_renderer._mjr_context.offSamples == 0
        rgb, masks = r.render_batch(_state(model)[None])
    finally:
        r.close()
    # the masks equal a plain single-sample segmentation render, and name only instances of the model
    plain = mujoco.Renderer(segmentation_model(r.model), TOP.height_px, TOP.width_px)
    plain.enable_segmentation_rendering()
    d = mujoco.MjData(r.model)
    mujoco.mj_setState(r.model, d, _state(model), mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_kinematics(r.model, d)
    mujoco.mj_camlight(r.model, d)
    plain.update_scene(d, camera="top", scene_option=r._option)
    seg = plain.render()
    plain.close()
    inst = instance_map(model)
    geom = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
    want = np.concatenate([[0], inst.geom_instance])[geom + 1]
    np.testing.assert_array_equal(masks[0, 0], want)
    seen = np.unique(masks[0, 0])
    assert seen.max() < len(inst.names)
    assert len(seen) > 256  # boxes with ids past one byte are in view
    assert rgb.shape == (1, 1, TOP.height_px, TOP.width_px, 3)


def test_an_undecodable_id_colour_is_a_render_error_naming_the_camera(monkeypatch):
    model = _many_geoms(offsamples=4)
    r = CpuRenderer(model, TOP)
    try:

        def blended(*args, **kwargs):  # what mujoco.Renderer raises on an averaged id colour
            raise IndexError("index 327 is out of bounds for axis 0 with size 302")

        monkeypatch.setattr(r._seg_renderer, "render", blended)
        with pytest.raises(RenderError, match=r"camera 'top'.*index 327"):
            r.render_batch(_state(model)[None])
    finally:
        r.close()
