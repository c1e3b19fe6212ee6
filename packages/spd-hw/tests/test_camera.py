import numpy as np
import pytest

import spd_sim
from spd_hw._camera import SimCamera, decode_jpeg, encode_jpeg, make_camera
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
