"""The one camera definition (`spd_sim.D405`): MuJoCo's cameras use it, and the crop that gives a real D405
frame the sim camera's intrinsics (`D405.crop_from`)."""

import dataclasses

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import spd_sim
from spd_sim import CAMERA_NAMES, D405, D405_COLOR, PinholeIntrinsics, SensorCrop

_MARKER_GROUP = 4  # the only geom group drawn in the render test: the markers, never the robot


def _optical_to_world(model, data, camera: str, p_cam_m: np.ndarray) -> np.ndarray:
    """Optical frame (x right, y down, z forward) -> world; MuJoCo's camera frame is x right, y up, z back."""
    cid = model.camera(camera).id
    R_world_cam = data.cam_xmat[cid].reshape(3, 3)
    return data.cam_xpos[cid] + R_world_cam @ (np.asarray(p_cam_m) * [1.0, -1.0, -1.0])


def test_the_numbers_of_the_camera_definition_are_pinned():
    assert (D405.width_px, D405.height_px, D405.fovy_deg) == (224, 168, 58.0)
    assert D405.focal_px == pytest.approx(151.540, abs=1e-3)
    hfov_deg = np.rad2deg(2 * np.arctan(D405.width_px / 2 / D405.focal_px))
    assert hfov_deg == pytest.approx(72.93, abs=0.01)
    k = D405.pinhole
    assert (k.fx_px, k.fy_px, k.cx_px, k.cy_px) == (D405.focal_px, D405.focal_px, 111.5, 83.5)


def test_every_mujoco_camera_of_the_robot_uses_the_one_definition():
    model = spd_sim.robot_model()
    for name in CAMERA_NAMES:
        cid = model.camera(name).id
        assert model.cam_fovy[cid] == pytest.approx(D405.fovy_deg)
        assert tuple(model.cam_resolution[cid]) == (D405.width_px, D405.height_px)


@pytest.mark.parametrize("camera", CAMERA_NAMES)
def test_mujoco_renders_a_point_on_the_pixel_the_pinhole_projects_it_to(camera):
    # Markers (1 cm spheres) at known points of the camera's optical frame, some near the image corners.
    uv_wanted = np.array([[111.5, 83.5], [20.0, 15.0], [205.0, 150.0], [30.0, 140.0], [190.0, 25.0]])
    depth_m = np.array([0.6, 0.5, 0.7, 0.45, 0.8])
    k = D405.pinhole
    p_cam = np.stack(
        [
            (uv_wanted[:, 0] - k.cx_px) / k.fx_px * depth_m,
            (uv_wanted[:, 1] - k.cy_px) / k.fy_px * depth_m,
            depth_m,
        ],
        -1,
    )
    spec = spd_sim.robot_spec()
    model0 = spec.compile()
    data0 = mujoco.MjData(model0)
    data0.qpos[spd_sim.joint_qpos_adr(model0)] = spd_sim.home_qpos()
    mujoco.mj_kinematics(model0, data0)
    mujoco.mj_camlight(model0, data0)
    for i, p in enumerate(p_cam):
        spec.worldbody.add_geom(
            name=f"marker{i}",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[0.01, 0, 0],
            pos=_optical_to_world(model0, data0, camera, p),
            group=_MARKER_GROUP,
            contype=0,
            conaffinity=0,
        )
    model = spec.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = data0.qpos
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    option = mujoco.MjvOption()
    option.geomgroup[:] = [g == _MARKER_GROUP for g in range(len(option.geomgroup))]
    with mujoco.Renderer(model, D405.height_px, D405.width_px) as renderer:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(data, camera=camera, scene_option=option)
        seg = renderer.render()[..., 0]
    for i, uv in enumerate(k.project(p_cam)):
        vs, us = np.nonzero(seg == model.geom(f"marker{i}").id)
        assert len(us) > 10, f"marker {i} not in the image"
        assert np.hypot(us.mean() - uv[0], vs.mean() - uv[1]) < 0.35, (i, us.mean(), vs.mean(), uv)


def test_the_crop_of_the_nominal_d405_frame_is_pinned():
    crop = D405.crop_from(D405_COLOR)
    assert (crop.x0_px, crop.y0_px, crop.width_px, crop.height_px) == (120, 4, 630, 472)
    assert (crop.out_width_px, crop.out_height_px, crop.pad_px) == (224, 168, 0)
    out = crop.output_intrinsics(D405_COLOR)
    assert np.abs(_reprojection_px(out, D405.pinhole)).max() < 0.17  # 0.16 px: at the top and bottom edges


def _reprojection_px(a: PinholeIntrinsics, b: PinholeIntrinsics) -> np.ndarray:
    """(n, 2) pixel difference of a grid of rays through `b`'s whole image, projected by `a` and by `b`."""
    u, v = np.meshgrid(np.linspace(-0.5, b.width_px - 0.5, 9), np.linspace(-0.5, b.height_px - 0.5, 7))
    rays = np.stack([(u.ravel() - b.cx_px) / b.fx_px, (v.ravel() - b.cy_px) / b.fy_px, np.ones(u.size)], -1)
    return a.project(rays) - b.project(rays)


@settings(max_examples=300, deadline=None)
@given(
    f_px=st.floats(360.0, 470.0),
    aspect=st.floats(0.98, 1.02),
    dcx_px=st.floats(-20.0, 20.0),
    dcy_px=st.floats(-20.0, 20.0),
)
def test_any_d405_calibration_gets_the_sim_intrinsics_within_0_25_px(f_px, aspect, dcx_px, dcy_px):
    sensor = PinholeIntrinsics(848, 480, f_px, f_px * aspect, 423.5 + dcx_px, 239.5 + dcy_px)
    crop = D405.crop_from(sensor)
    assert np.abs(_reprojection_px(crop.output_intrinsics(sensor), D405.pinhole)).max() < 0.25


def test_a_sensor_that_sees_less_than_58_degrees_gets_a_black_border():
    # 480 rows at fy = 240 / tan(29 deg) = 432.98 px span exactly 58 degrees: the window's height is 480.
    edge_fy = 240 / np.tan(np.deg2rad(29.0))
    inside = dataclasses.replace(D405_COLOR, fy_px=edge_fy, cy_px=239.5)
    assert D405.crop_from(inside).height_px == 480 and D405.crop_from(inside).pad_px == 0
    beyond = dataclasses.replace(inside, fy_px=edge_fy + 1.0)  # 481 rows: one past the frame
    assert D405.crop_from(beyond).pad_px == 1


def test_bad_intrinsics_fail_clearly():
    with pytest.raises(spd_sim.InvalidInputError, match="positive"):
        PinholeIntrinsics(848, 480, 0.0, 426.0, 424.0, 240.0)
    assert isinstance(D405.crop_from(D405_COLOR), SensorCrop)
