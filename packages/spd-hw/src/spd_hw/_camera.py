"""Cameras: RealSense D405, OpenCV capture and a sim camera, JPEG-encoded with OpenCV, and the camera process.

Backends (`CAMERA_BACKENDS`), each `read() -> (rgb (H, W, 3) uint8, capture_t_ns)`:
    sim        renders one of spd-sim's cameras (`spd_sim.CAMERA_NAMES`) with `mujoco.Renderer` at 224x168;
               the robot pose comes from the arm and hand state topics (`set_robot_q`). MUJOCO_GL defaults to
               `egl` (headless) when unset. `sensor="d405"` emulates the real camera: the 848x480 frame of a
               D405 (`spd_sim.D405_COLOR`) rendered, then the real capture's `crop_to_sim`.
    opencv     `cv2.VideoCapture(device)` (a V4L2 index or a path/URL); with the device's `intrinsics` the same
               crop as realsense, without them a centre crop to 4:3 (never a squash).
    realsense  pyrealsense2 (optional extra `spd-hw[realsense]`), colour stream of the camera `serial`.

Real frames go through `crop_to_sim`: the window `spd_sim.D405.crop_from(sensor intrinsics)` of the 848x480
frame (for the nominal `spd_sim.D405_COLOR`: x 120..749, y 4..475), area-resized to 224x168, so that a point
lands on the pixel where the sim camera (58 degrees vertical, 4:3) sees it. A straight resize of the 16:9
frame would squash it (up to 20 px off at the image edge).
The camera process publishes `cam_<camera>` (`CameraFrame`: JPEG bytes + capture time) at 30 fps.
"""

from __future__ import annotations

import dataclasses
import importlib
import logging
import os
import time

import numpy as np

from spd_hw._errors import BackendUnavailable, SpdHwError, UnknownNameError, lookup
from spd_hw._launcher import GraphConfig
from spd_hw._messages import ArmState, CameraFrame, HandState
from spd_hw._node import Node
from spd_hw._node_settings import CameraSettings
from spd_sim import D405, D405_COLOR, CameraIntrinsics, PinholeIntrinsics, SensorCrop, joints
from spd_sim.rates import CAMERA_FPS

os.environ.setdefault("MUJOCO_GL", "egl")
_log = logging.getLogger(__name__)

WIDTH_PX, HEIGHT_PX = D405.width_px, D405.height_px  # spd-sim's camera, the one definition (224 x 168)
JPEG_QUALITY = 90


def encode_jpeg(rgb: np.ndarray, quality: int = JPEG_QUALITY) -> np.ndarray:
    """(H, W, 3) RGB uint8 -> JPEG bytes as a (n,) uint8 array."""
    import cv2

    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise SpdHwError(f"JPEG encoding failed for an image of shape {rgb.shape}")
    return buf.reshape(-1)


def decode_jpeg(jpeg: np.ndarray) -> np.ndarray:
    """JPEG bytes -> (H, W, 3) RGB uint8."""
    import cv2

    bgr = cv2.imdecode(np.asarray(jpeg, np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise SpdHwError("not a decodable JPEG")
    return bgr[..., ::-1]


_NAMED_SENSORS = {"d405": D405_COLOR}
"""Sensors the sim backend emulates by name (`SimCamera(sensor="d405")`)."""


def sim_camera_for(width_px: int, height_px: int) -> CameraIntrinsics:
    """spd-sim's camera (`D405`: 58 degrees vertical) at an output size of `width_px` x `height_px`."""
    return dataclasses.replace(D405, width_px=width_px, height_px=height_px)


def centre_crop(sensor_width_px: int, sensor_height_px: int, sim: CameraIntrinsics = D405) -> SensorCrop:
    """The largest centred window of a sensor frame with `sim`'s aspect ratio (a source without intrinsics:
    square pixels kept, field of view unmatched)."""
    aspect = sim.width_px / sim.height_px
    w = min(sensor_width_px, round(sensor_height_px * aspect))
    h = min(sensor_height_px, round(w / aspect))
    x0, y0 = (sensor_width_px - w) // 2, (sensor_height_px - h) // 2
    return SensorCrop(x0, y0, w, h, sim.width_px, sim.height_px, sensor_width_px, sensor_height_px)


def crop_to_sim(rgb: np.ndarray, crop: SensorCrop) -> np.ndarray:
    """(H, W, 3) sensor frame -> (crop.out_height_px, crop.out_width_px, 3): `crop`'s window (black where it
    reaches past the frame), area-resized (OpenCV INTER_AREA: sensor pixel u -> (u - x0 + 0.5) sx - 0.5)."""
    import cv2

    h, w = rgb.shape[:2]
    if (w, h) != (crop.sensor_width_px, crop.sensor_height_px):
        raise SpdHwError(
            f"camera frame is {w}x{h} px but the crop was made for {crop.sensor_width_px}x"
            f"{crop.sensor_height_px} px (the stream's intrinsics)"
        )
    pad = crop.pad_px
    if pad:
        rgb = cv2.copyMakeBorder(rgb, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    x0, y0 = crop.x0_px + pad, crop.y0_px + pad
    window = rgb[y0 : y0 + crop.height_px, x0 : x0 + crop.width_px]
    return cv2.resize(window, (crop.out_width_px, crop.out_height_px), interpolation=cv2.INTER_AREA)


def _warn_if_padded(camera: str, sensor: PinholeIntrinsics, crop: SensorCrop) -> None:
    if crop.pad_px:
        _log.warning(
            "camera %r sees less than the sim camera (%.1f degrees vertically, sim %.1f): %d px of black border",
            camera,
            np.rad2deg(2 * np.arctan(sensor.height_px / 2 / sensor.fy_px)),
            D405.fovy_deg,
            crop.pad_px,
        )


def _set_sensor_intrinsics(spec, camera: str, sensor: PinholeIntrinsics) -> None:
    """Give MuJoCo camera `camera` of `spec` the intrinsics of a real sensor (size, focal lengths, principal
    point) in place of spd-sim's fovy. MuJoCo's `principal_pixel` is the offset of the image centre from the
    principal point ((W-1)/2 - cx, (H-1)/2 - cy): checked by rendering in spd-hw's tests/test_camera.py."""
    cam = spec.camera(camera)
    cam.resolution = [sensor.width_px, sensor.height_px]
    cam.sensor_size = [sensor.width_px * 1e-6, sensor.height_px * 1e-6]  # 1 um pixels; only ratios matter
    cam.focal_pixel = [sensor.fx_px, sensor.fy_px]
    cam.principal_pixel = [
        (sensor.width_px - 1) / 2 - sensor.cx_px,
        (sensor.height_px - 1) / 2 - sensor.cy_px,
    ]
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, sensor.width_px)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, sensor.height_px)


def _render_model(sensor_camera: tuple[str, PinholeIntrinsics] | None = None):
    """spd-sim's robot plus what a camera needs and the bare robot lacks: lights and a table-top plane
    (visual only: no collisions, no physics). `sensor_camera` (name, intrinsics): that camera gets a real
    sensor's intrinsics (`_set_sensor_intrinsics`)."""
    import mujoco

    import spd_sim

    spec = spd_sim.robot_spec()
    if sensor_camera is not None:
        _set_sensor_intrinsics(spec, *sensor_camera)
    spec.worldbody.add_light(
        pos=[0.3, 0.0, 1.5], dir=[0.0, 0.0, -1.0], diffuse=[0.7, 0.7, 0.7], castshadow=False
    )
    spec.worldbody.add_light(
        pos=[1.2, 0.0, 1.0], dir=[-0.7, 0.0, -0.7], diffuse=[0.4, 0.4, 0.4], castshadow=False
    )
    spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.6, 0.8, 0.01],
        pos=[0.4, 0.0, 0.0],
        rgba=[0.55, 0.5, 0.45, 1],
        contype=0,
        conaffinity=0,
    )
    spec.visual.headlight.ambient = [0.3, 0.3, 0.3]
    spec.visual.quality.offsamples = 0  # no MSAA: a third of the cost under software rendering
    return spec.compile()


class SimCamera:
    """Render spd-sim camera `camera` of the bimanual robot at the pose set by `set_robot_q`.

    `sensor` (a `PinholeIntrinsics`, its fields as a dict, or "d405" for `spd_sim.D405_COLOR`): emulate a
    real camera instead: render the sensor's full frame (848x480 for a D405) through that camera with the
    sensor's intrinsics, then take the real capture path (`crop_to_sim`). About 10x the pixels to render.
    """

    def __init__(
        self,
        camera: str,
        width_px: int = WIDTH_PX,
        height_px: int = HEIGHT_PX,
        sensor: PinholeIntrinsics | dict | str | None = None,
    ):
        import mujoco

        import spd_sim

        if camera not in spd_sim.CAMERA_NAMES:
            raise UnknownNameError("camera", camera, spd_sim.CAMERA_NAMES)
        if isinstance(sensor, str):
            sensor = lookup(_NAMED_SENSORS, "camera sensor", sensor)
        elif isinstance(sensor, dict):
            sensor = PinholeIntrinsics(**sensor)
        self.sensor: PinholeIntrinsics | None = sensor
        self.crop = None if sensor is None else sim_camera_for(width_px, height_px).crop_from(sensor)
        if sensor is not None:
            width_px, height_px = sensor.width_px, sensor.height_px
        self.mujoco = mujoco
        self.model = _render_model(None if sensor is None else (camera, sensor))
        self.data = mujoco.MjData(self.model)
        self.scene_option = mujoco.MjvOption()
        # Visual groups, plus collision geoms where a body has no visual geom (Menagerie's offline stand-ins).
        from spd_sim import render_geom_groups

        self.scene_option.geomgroup[:] = render_geom_groups(self.model)
        self.qpos_adr = spd_sim.joint_qpos_adr(self.model)
        self.set_robot_q(spd_sim.home_qpos())
        self.renderer = mujoco.Renderer(self.model, height_px, width_px)
        self.camera = camera

    def set_robot_q(self, q56_rad: np.ndarray) -> None:
        self.data.qpos[self.qpos_adr] = q56_rad
        self.mujoco.mj_kinematics(self.model, self.data)
        self.mujoco.mj_camlight(self.model, self.data)

    def read(self) -> tuple[np.ndarray, int]:
        self.renderer.update_scene(self.data, camera=self.camera, scene_option=self.scene_option)
        t_ns = time.monotonic_ns()
        rgb = self.renderer.render()
        return (rgb if self.crop is None else crop_to_sim(rgb, self.crop)), t_ns

    def close(self) -> None:
        self.renderer.close()


class OpenCvCamera:
    """`cv2.VideoCapture(device)`. With the device's `intrinsics` (a `PinholeIntrinsics`, or its fields as a
    dict) frames get the sim camera's intrinsics (`crop_to_sim`); without, a centre crop to the sim camera's
    aspect ratio (4:3), then the resize."""

    def __init__(
        self,
        camera: str,
        device: int | str = 0,
        width_px: int = WIDTH_PX,
        height_px: int = HEIGHT_PX,
        intrinsics: PinholeIntrinsics | dict | None = None,
    ):
        import cv2

        self.cap = cv2.VideoCapture(device)
        if not self.cap.isOpened():
            raise SpdHwError(f"camera {camera!r}: OpenCV cannot open device {device!r}")
        self.camera = camera
        self.sim = sim_camera_for(width_px, height_px)
        self.sensor = PinholeIntrinsics(**intrinsics) if isinstance(intrinsics, dict) else intrinsics
        self.crop: SensorCrop | None = None
        if self.sensor is not None:
            self.crop = self.sim.crop_from(self.sensor)
            _warn_if_padded(camera, self.sensor, self.crop)

    def read(self) -> tuple[np.ndarray, int]:
        ok, bgr = self.cap.read()
        t_ns = time.monotonic_ns()
        if not ok:
            raise SpdHwError("OpenCV capture returned no frame")
        if self.crop is None:
            self.crop = centre_crop(bgr.shape[1], bgr.shape[0], self.sim)
        return crop_to_sim(bgr, self.crop)[..., ::-1], t_ns

    def close(self) -> None:
        self.cap.release()


class RealSenseCamera:
    """RealSense D405 colour stream, 848x480 at 30 fps, through `crop_to_sim` with the camera's own factory
    intrinsics (read from the stream at start) to the sim camera's 224x168, 58 degrees vertical."""

    def __init__(
        self, camera: str, serial: str | None = None, width_px: int = WIDTH_PX, height_px: int = HEIGHT_PX
    ):
        try:
            rs = importlib.import_module("pyrealsense2")
        except ImportError as e:
            raise BackendUnavailable(
                "camera backend 'realsense' needs pyrealsense2: install the extra `spd-hw[realsense]`, "
                "or use backend 'opencv' or 'sim'"
            ) from e
        self.pipeline = rs.pipeline()
        cfg = rs.config()
        if serial:
            cfg.enable_device(serial)
        cfg.enable_stream(
            rs.stream.color, D405_COLOR.width_px, D405_COLOR.height_px, rs.format.rgb8, CAMERA_FPS
        )
        profile = self.pipeline.start(cfg)
        intr = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        self.sensor = PinholeIntrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy)
        self.crop = sim_camera_for(width_px, height_px).crop_from(self.sensor)
        _warn_if_padded(camera, self.sensor, self.crop)

    def read(self) -> tuple[np.ndarray, int]:
        frames = self.pipeline.wait_for_frames()
        t_ns = time.monotonic_ns()
        rgb = np.asanyarray(frames.get_color_frame().get_data())
        return crop_to_sim(rgb, self.crop), t_ns

    def close(self) -> None:
        self.pipeline.stop()


CAMERA_BACKENDS = {"sim": SimCamera, "opencv": OpenCvCamera, "realsense": RealSenseCamera}


def make_camera(backend: str, camera: str, **kwargs):
    return lookup(CAMERA_BACKENDS, "camera backend", backend)(camera, **kwargs)


def run_camera_node(name: str, settings: CameraSettings, graph: GraphConfig) -> int:
    camera, backend_name = settings.camera, settings.backend
    node = Node.for_process(name, graph.run_dir)
    cam = make_camera(backend_name, camera, **settings.backend_args)
    state_subs = []
    if backend_name == "sim":
        # The sim camera shows the robot where the arm and hand processes say it is.
        for side in joints.SIDES:
            for kind, cls, sl in (
                ("arm", ArmState, joints.arm_slice(side)),
                ("hand", HandState, joints.hand_slice(side)),
            ):
                publisher = settings.pose_from.get(f"{side}_{kind}")
                if publisher:
                    topic = ArmState.topic(side) if kind == "arm" else HandState.topic(side)
                    state_subs.append((node.subscribe(publisher, [topic]), topic, cls, sl))
    q = cam.data.qpos[cam.qpos_adr].copy() if backend_name == "sim" else None
    topic = CameraFrame.topic(camera)

    def tick() -> None:
        if state_subs:
            for sub, t, cls, sl in state_subs:
                sub.poll()
                got = sub.get(t, cls)
                if got is not None:
                    q[sl] = got[0].q_rad
            cam.set_robot_q(q)
        rgb, t_ns = cam.read()
        node.publish_msg(CameraFrame(jpeg=encode_jpeg(rgb), capture_t_ns=np.int64(t_ns)), topic=topic)

    try:
        node.spin(settings.fps, tick)
    finally:
        cam.close()
        node.close()
    return 0
