import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import spd_sim
from spd_hw._camera import SimCamera, centre_crop, crop_to_sim, decode_jpeg, encode_jpeg, make_camera
from spd_hw._errors import BackendUnavailable, SpdHwError, UnknownNameError


def test_sim_camera_renders_224_by_168_and_jpeg_round_trips():
    cam = SimCamera("top")
    rgb, t_ns = cam.read()
    assert rgb.shape == (168, 224, 3) and rgb.dtype == np.uint8 and t_ns > 0
    assert rgb.std() > 5  # not a blank frame
    jpeg = encode_jpeg(rgb)
    assert jpeg.dtype == np.uint8 and jpeg[:2].tobytes() == b"\xff\xd8"
    back = decode_jpeg(jpeg)
    assert back.shape == rgb.shape and np.abs(back.astype(int) - rgb).mean() < 8
    cam.close()


def test_the_wrist_camera_follows_the_robot_pose():
    cam = SimCamera("left_wrist")
    a, _ = cam.read()
    q = spd_sim.home_qpos()
    q[0] += 0.6  # yaw the left arm
    cam.set_robot_q(q)
    b, _ = cam.read()
    assert np.abs(a.astype(int) - b).mean() > 2
    cam.close()


def test_optional_and_unknown_backends_fail_clearly():
    with pytest.raises(BackendUnavailable, match=r"spd-hw\[realsense\]"):
        make_camera("realsense", "top")
    with pytest.raises(UnknownNameError, match="opencv"):
        make_camera("nope", "top")
    with pytest.raises(UnknownNameError, match="left_wrist"):
        SimCamera("side")
    with pytest.raises(SpdHwError, match="cannot open"):
        make_camera("opencv", "top", device="/nonexistent/video")
    with pytest.raises(SpdHwError):
        decode_jpeg(np.zeros(10, np.uint8))


def test_opencv_capture_reads_and_resizes_a_real_video_source(tmp_path):
    import cv2

    path = str(tmp_path / "clip.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30, (320, 240))
    for _i in range(3):
        writer.write(np.full((240, 320, 3), (0, 0, 200), np.uint8))  # BGR: red
    writer.release()
    cam = make_camera("opencv", "top", device=path)
    rgb, t_ns = cam.read()
    assert rgb.shape == (168, 224, 3) and t_ns > 0
    assert rgb[..., 0].mean() > 150 and rgb[..., 2].mean() < 50  # RGB order out
    cam.close()


# --- real frames see what the sim camera sees -------------------------------------------------------------
# A scene point's sim pixel comes from the camera matrix MuJoCo uses (the model's fovy and resolution, the
# camera's pose from `mj_kinematics`); its real pixel from a generated 848x480 frame with a dot where a
# pinhole with the D405's real intrinsics (`spd_sim.D405_COLOR`) sees it, run through the real capture path.


@pytest.fixture(scope="module")
def top_camera():
    """(R_world_cam (3, 3) of the optical frame, p_world_cam (3,) [m], sim pinhole from the model's camera)."""
    import mujoco

    model = spd_sim.robot_model()
    data = mujoco.MjData(model)
    data.qpos[spd_sim.joint_qpos_adr(model)] = spd_sim.home_qpos()
    mujoco.mj_kinematics(model, data)
    cid = model.camera("top").id
    width, height = model.cam_resolution[cid]
    f = 0.5 * height / np.tan(np.deg2rad(model.cam_fovy[cid]) / 2)
    sim = spd_sim.PinholeIntrinsics(int(width), int(height), f, f, (width - 1) / 2, (height - 1) / 2)
    R_world_cam = data.cam_xmat[cid].reshape(3, 3) * [1.0, -1.0, -1.0]  # MuJoCo (y up, z back) -> optical
    return R_world_cam, data.cam_xpos[cid].copy(), sim


def _dot_frame(uv_px: np.ndarray, sensor=spd_sim.D405_COLOR, sigma_px: float = 2.5) -> np.ndarray:
    """(H, W, 3) uint8 sensor frame, black but for a Gaussian dot centred on sensor pixel `uv_px`."""
    v, u = np.mgrid[0 : sensor.height_px, 0 : sensor.width_px]
    dot = np.exp(-((u - uv_px[0]) ** 2 + (v - uv_px[1]) ** 2) / (2 * sigma_px**2))
    return np.repeat((255 * dot).astype(np.uint8)[..., None], 3, -1)


def _centroid_px(rgb: np.ndarray) -> np.ndarray:
    w = rgb[..., 0].astype(float)
    v, u = np.mgrid[0 : rgb.shape[0], 0 : rgb.shape[1]]
    return np.array([(w * u).sum() / w.sum(), (w * v).sum() / w.sum()])


def _both_pixels(p_world_m, top_camera, capture) -> tuple[np.ndarray, np.ndarray]:
    R_world_cam, p_world_cam, sim = top_camera
    p_cam = R_world_cam.T @ (np.asarray(p_world_m) - p_world_cam)
    frame = _dot_frame(spd_sim.D405_COLOR.project(p_cam))
    return sim.project(p_cam), _centroid_px(capture(frame))


def _real_capture(frame: np.ndarray) -> np.ndarray:
    return crop_to_sim(frame, spd_sim.D405.crop_from(spd_sim.D405_COLOR))


def _squashing_resize(frame: np.ndarray) -> np.ndarray:
    """The capture path before the crop: 848x480 resized straight to 224x168."""
    import cv2

    return cv2.resize(frame, (224, 168), interpolation=cv2.INTER_AREA)


# World points on the table [m]: the workspace centre and towards the image's corners.
_TABLE_POINTS_M = [
    (0.42, 0.0, 0.0),
    (0.30, 0.28, 0.0),
    (0.55, -0.30, 0.02),
    (0.25, -0.20, 0.10),
    (0.60, 0.35, 0.0),
]


@pytest.mark.parametrize("p_world_m", _TABLE_POINTS_M)
def test_the_real_capture_puts_a_scene_point_on_the_sim_cameras_pixel(p_world_m, top_camera):
    sim_uv, real_uv = _both_pixels(p_world_m, top_camera, _real_capture)
    assert np.all((sim_uv > 5) & (sim_uv < [219, 163])), sim_uv  # in view
    assert np.hypot(*(real_uv - sim_uv)) < 1.0, (sim_uv, real_uv)


def test_the_squashing_resize_misses_the_sim_pixel_by_more_than_1_px(top_camera):
    # The same check on the path this replaced fails: off-centre points land several pixels away.
    errors = [
        np.hypot(*np.subtract(*_both_pixels(p, top_camera, _squashing_resize))) for p in _TABLE_POINTS_M
    ]
    assert max(errors) > 5.0 and sum(e > 1.0 for e in errors) >= 3, errors


@settings(max_examples=60, deadline=None)
@given(u_px=st.floats(8.0, 216.0), v_px=st.floats(8.0, 160.0), depth_m=st.floats(0.15, 1.5))
def test_any_point_in_view_lands_within_1_px_through_the_real_capture(u_px, v_px, depth_m, top_camera):
    R_world_cam, p_world_cam, sim = top_camera
    p_cam = depth_m * np.array([(u_px - sim.cx_px) / sim.fx_px, (v_px - sim.cy_px) / sim.fy_px, 1.0])
    sim_uv, real_uv = _both_pixels(p_world_cam + R_world_cam @ p_cam, top_camera, _real_capture)
    assert np.hypot(*(real_uv - sim_uv)) < 1.0, (sim_uv, real_uv)


def test_a_frame_of_another_size_than_the_streams_intrinsics_fails_clearly():
    crop = spd_sim.D405.crop_from(spd_sim.D405_COLOR)
    with pytest.raises(SpdHwError, match="848x480"):
        crop_to_sim(np.zeros((720, 1280, 3), np.uint8), crop)


def test_a_narrower_sensor_gets_a_black_border_not_a_stretch():
    narrow = dataclasses.replace(spd_sim.D405_COLOR, fy_px=470.0, fx_px=470.0)  # 54 degrees vertically
    crop = spd_sim.D405.crop_from(narrow)
    assert crop.pad_px > 0
    out = crop_to_sim(np.full((480, 848, 3), 200, np.uint8), crop)
    assert out.shape == (168, 224, 3) and out[0].max() < 200 and out[84, 112, 0] == 200


def test_opencv_capture_centre_crops_a_16_by_9_source_to_4_by_3(tmp_path):
    import cv2

    path = str(tmp_path / "wide.avi")
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"MJPG"), 30, (640, 360))
    frame = np.zeros((360, 640, 3), np.uint8)
    frame[:, :80] = (0, 0, 255)  # red bars in the outer 80 columns each side: outside the 480x360 4:3 window
    frame[:, -80:] = (0, 0, 255)
    for _i in range(3):
        writer.write(frame)
    writer.release()
    cam = make_camera("opencv", "top", device=path)
    rgb, _ = cam.read()
    assert rgb.shape == (168, 224, 3)
    assert rgb[:, 4:-4, 0].max() < 60  # the bars are cropped away, not squashed in
    cam.close()
    assert centre_crop(640, 360) == spd_sim.SensorCrop(80, 0, 480, 360, 224, 168, 640, 360)


# --- the emulated D405: MuJoCo renders the real sensor's frame, the real capture path crops it -------------


def _marker_renders(sensor, p_cam_m: np.ndarray, camera: str = "top"):
    """Render 1 cm markers at optical-frame points `p_cam_m` (n, 3) [m] of `camera`, only the markers drawn
    (white on black): through the sim camera (224x168) and through the camera with `sensor`'s intrinsics
    (its full frame). Returns (sim rgb, sensor rgb, list of per-marker sensor rgb)."""
    import mujoco

    from spd_hw._camera import _set_sensor_intrinsics

    def build(with_sensor: bool, only: int | None):
        spec = spd_sim.robot_spec()
        if with_sensor:
            _set_sensor_intrinsics(spec, camera, sensor)
        m0 = spec.compile()
        d0 = mujoco.MjData(m0)
        mujoco.mj_kinematics(m0, d0)
        cid = m0.camera(camera).id
        R_world_cam = d0.cam_xmat[cid].reshape(3, 3) * [1.0, -1.0, -1.0]
        for i, p in enumerate(p_cam_m):
            if only is None or only == i:
                spec.worldbody.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[0.01, 0, 0],
                    pos=d0.cam_xpos[cid] + R_world_cam @ p,
                    rgba=[1, 1, 1, 1],
                    group=4,
                    contype=0,
                    conaffinity=0,
                )
        spec.visual.headlight.ambient = [1, 1, 1]
        spec.visual.headlight.diffuse = [0, 0, 0]
        spec.visual.quality.offsamples = 0
        model = spec.compile()
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        option = mujoco.MjvOption()
        option.geomgroup[:] = [g == 4 for g in range(len(option.geomgroup))]
        w, h = (sensor.width_px, sensor.height_px) if with_sensor else (224, 168)
        with mujoco.Renderer(model, h, w) as renderer:
            renderer.update_scene(data, camera=camera, scene_option=option)
            return renderer.render()

    return [build(True, i) for i in range(len(p_cam_m))], [build(False, i) for i in range(len(p_cam_m))]


_OPTICAL_POINTS_M = np.array([[0.0, 0.0, 0.6], [-0.3, -0.2, 0.5], [0.35, 0.2, 0.6], [-0.25, 0.22, 0.55]])


def test_mujoco_renders_the_sensor_camera_with_the_sensors_intrinsics():
    # An off-centre principal point in both axes, so a sign slip in `principal_pixel` shows.
    sensor = dataclasses.replace(spd_sim.D405_COLOR, cy_px=228.0)
    sensor_frames, _ = _marker_renders(sensor, _OPTICAL_POINTS_M)
    for frame, uv in zip(sensor_frames, sensor.project(_OPTICAL_POINTS_M), strict=True):
        assert np.hypot(*(_centroid_px(frame) - uv)) < 0.35, (_centroid_px(frame), uv)


def test_the_emulated_d405_through_the_real_crop_matches_the_sim_camera_within_1_px():
    sensor_frames, sim_frames = _marker_renders(spd_sim.D405_COLOR, _OPTICAL_POINTS_M)
    crop = spd_sim.D405.crop_from(spd_sim.D405_COLOR)
    for sensor_frame, sim_frame in zip(sensor_frames, sim_frames, strict=True):
        real_uv, sim_uv = _centroid_px(crop_to_sim(sensor_frame, crop)), _centroid_px(sim_frame)
        assert np.hypot(*(real_uv - sim_uv)) < 1.0, (real_uv, sim_uv)
        squashed_uv = _centroid_px(_squashing_resize(sensor_frame))
        if abs(sim_uv[0] - 111.5) > 30:  # off-centre: the old path misses
            assert np.hypot(*(squashed_uv - sim_uv)) > 3.0


def test_the_sim_backend_emulates_the_d405_through_the_real_capture_path():
    direct, emulated = SimCamera("top"), SimCamera("top", sensor="d405")
    assert emulated.renderer.width == 848 and emulated.renderer.height == 480
    a, _ = direct.read()
    b, _ = emulated.read()
    assert b.shape == a.shape == (168, 224, 3)
    assert np.abs(a.astype(float) - b).mean() < 3.0  # the same view (edges differ by filtering only)
    with pytest.raises(UnknownNameError, match="d405"):
        SimCamera("top", sensor="d435")
    direct.close()
    emulated.close()


def test_spd_teleop_sim_camera_sensor_d405_gives_each_camera_node_the_emulated_sensor():
    from spd_hw._teleop import SimTeleopConfig, sim_station

    station = sim_station(SimTeleopConfig(cameras=("top",), camera_sensor="d405"))
    settings = station.cameras["top"]
    assert settings.backend == "sim" and settings.backend_args == {"sensor": "d405"}
    cam = make_camera(settings.backend, "top", **settings.backend_args)  # what run_camera_node does
    assert cam.crop == spd_sim.D405.crop_from(spd_sim.D405_COLOR)
    rgb, _ = cam.read()
    assert rgb.shape == (168, 224, 3)
    cam.close()
    assert sim_station(SimTeleopConfig(cameras=("top",))).cameras["top"].backend_args == {}
