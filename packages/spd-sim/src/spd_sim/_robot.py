"""The bimanual robot: two I2RT YAM Pro arms, each with a Sharpa Wave hand on its flange, built with MjSpec.

Frames: world +x points from the robot bases towards the operator side of the table (the arms face +x),
+y to the robot's left, +z up; the table top is at z = 0. Left arm base at y = +`base_offset_y_m`.

Pipeline (each step is a function below):
    1. `_arm_spec`     Menagerie `i2rt_yam/yam.xml`, gripper removed (bodies, finger equality, actuator),
                       keyframe and light removed, YAM Pro J4 motor applied.
    2. `_hand_spec`    Menagerie `sharpa_wave/{side}_hand.xml`, keyframe removed, gravity compensation on.
    3. `add_robot`     attaches arm + hand per side into a parent spec and renames to the canonical names in
                       `spd_sim.joints` (`left_joint1`, `left_thumb_CMC_FE`, ...), adds cameras and sites.
Physics options (timestep, integrator, cone, no-slip) are set on the assembled model by
`spd_sim._physics.apply_physics_options`, never inherited from a child (MjSpec.attach keeps the parent's).

YAM Pro motors: the stock YAM has DM4340 (40:1) motors on J1-J3 and DM4310 (10:1) on J4-J6. The YAM Pro
replaces J3 and J4 with 40:1 motors to carry the hands. Menagerie's stock model already gives J3 the
`dm4340` class (armature 0.032 kg m^2, force range +-28 Nm, kp 40, kv 2.5), so J3 is unchanged; J4 is
moved from `dm4310` (armature 0.0018, +-10 Nm) to the same DM4340-class numbers: armature 0.032 kg m^2
(rotor inertia scales with the gear ratio squared, which is why it is ~18x the 10:1 motor's), force range
+-28 Nm (the DM4340's peak torque), frictionloss 0.1 Nm (unchanged YAM default), damping 0 (the position
actuator's kv = 2.5 Nm s/rad supplies the damping, as on J1-J3), kp 40 Nm/rad (the J1-J3 gain).
"""

from __future__ import annotations

import dataclasses
import os

import mujoco
import numpy as np

from spd_sim import joints
from spd_sim._errors import InvalidInputError, MenagerieModelError

YAM_ROBOT = "i2rt_yam"
YAM_ENTRY = "yam"
HAND_ROBOT = "sharpa_wave"

CAMERA_NAMES: tuple[str, ...] = ("top", "left_wrist", "right_wrist")
"""Camera names, fixed: the top camera between the arms and the ulnar-side wrist camera of each hand."""

FINGERTIP_SITES: dict[str, tuple[str, ...]] = {
    side: tuple(f"{side}_{finger}_fingertip" for finger in joints.FINGERS) for side in joints.SIDES
}
WRIST_SITES: dict[str, str] = {side: f"{side}_wrist_site" for side in joints.SIDES}
"""The hand's wrist frame (palm base, +z along the fingers); the wrist IK target frame."""
PALM_BODIES: dict[str, str] = {side: f"{side}_hand_C_MC" for side in joints.SIDES}


@dataclasses.dataclass(frozen=True)
class MotorClass:
    """Joint and position-actuator parameters of one motor class. SI units (kg m^2, Nm, Nm/rad, Nm s/rad)."""

    armature_kgm2: float
    force_limit_nm: float
    kp_nm_per_rad: float
    kv_nm_s_per_rad: float
    frictionloss_nm: float = 0.1
    damping_nm_s_per_rad: float = 0.0


DM4340 = MotorClass(armature_kgm2=0.032, force_limit_nm=28.0, kp_nm_per_rad=40.0, kv_nm_s_per_rad=2.5)
"""40:1 DM4340 as Menagerie's `dm4340` class models it."""


@dataclasses.dataclass(frozen=True)
class PinholeIntrinsics:
    """A pinhole camera as RealSense (`rs2_intrinsics`) and OpenCV describe one, lens distortion not modelled.

    A point (x right, y down, z forward) [m] in the camera's optical frame lands on pixel
    (u, v) = (fx_px x / z + cx_px, fy_px y / z + cy_px) [px], where (0, 0) is the centre of the top-left pixel
    and (width_px - 1, height_px - 1) the centre of the bottom-right one (librealsense's pixel convention).
    """

    width_px: int
    height_px: int
    fx_px: float
    fy_px: float
    cx_px: float
    cy_px: float

    def __post_init__(self) -> None:
        if self.width_px <= 0 or self.height_px <= 0 or self.fx_px <= 0 or self.fy_px <= 0:
            raise InvalidInputError(
                f"pinhole intrinsics need a positive size and focal lengths, got {self.width_px} x "
                f"{self.height_px} px, fx {self.fx_px}, fy {self.fy_px}"
            )

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) camera matrix K: homogeneous pixel = K @ p_cam."""
        return np.array([[self.fx_px, 0.0, self.cx_px], [0.0, self.fy_px, self.cy_px], [0.0, 0.0, 1.0]])

    def project(self, p_cam_m: np.ndarray) -> np.ndarray:
        """(..., 3) points [m] in the optical frame (z > 0 in front) -> (..., 2) pixel (u, v) [px]."""
        p = np.asarray(p_cam_m, float)
        return np.stack(
            [
                self.fx_px * p[..., 0] / p[..., 2] + self.cx_px,
                self.fy_px * p[..., 1] / p[..., 2] + self.cy_px,
            ],
            -1,
        )


@dataclasses.dataclass(frozen=True)
class SensorCrop:
    """The window of a sensor's frame that, resized to the sim camera's size, has the sim camera's intrinsics.

    The window is whole sensor pixels, columns [x0_px, x0_px + width_px), rows [y0_px, y0_px + height_px); it
    may reach past the frame when the sensor sees less than the sim camera (`pad_px` > 0: those pixels are
    black). Resizing it to `out_width_px` x `out_height_px` maps sensor pixel u to (u - x0_px + 0.5) * sx - 0.5
    (the pixel-area convention of OpenCV's resize), sx = out_width_px / width_px, and the same for v.
    """

    x0_px: int
    y0_px: int
    width_px: int
    height_px: int
    out_width_px: int
    out_height_px: int
    sensor_width_px: int
    sensor_height_px: int

    @property
    def pad_px(self) -> int:
        """Most pixels the window reaches past any edge of the sensor's frame (0 when it lies inside)."""
        return max(
            0,
            -self.x0_px,
            -self.y0_px,
            self.x0_px + self.width_px - self.sensor_width_px,
            self.y0_px + self.height_px - self.sensor_height_px,
        )

    def output_intrinsics(self, sensor: PinholeIntrinsics) -> PinholeIntrinsics:
        """The intrinsics of `sensor`'s frame after this crop and resize (compare with the sim camera's)."""
        sx, sy = self.out_width_px / self.width_px, self.out_height_px / self.height_px
        return PinholeIntrinsics(
            self.out_width_px,
            self.out_height_px,
            sensor.fx_px * sx,
            sensor.fy_px * sy,
            (sensor.cx_px - self.x0_px + 0.5) * sx - 0.5,
            (sensor.cy_px - self.y0_px + 0.5) * sy - 0.5,
        )


@dataclasses.dataclass(frozen=True)
class CameraIntrinsics:
    """The sim (and training) camera: a centred pinhole with square pixels, given by its vertical field of view.

    The D405 colour stream has about 87 x 58 degrees field of view (16:9, 848 x 480). SPD renders 224 x 168
    (4:3): we keep the 58 degree vertical field of view, which gives 72.9 degrees horizontally. MuJoCo's
    cameras (`fovy`, `resolution`), the renderers and the real capture (`crop_from` a D405's own intrinsics)
    all read this one definition, `D405`.
    """

    width_px: int = 224
    """Image width [px]: every camera of the stack (render, real, training images) is this size."""
    height_px: int = 168
    """Image height [px]; images are (height_px, width_px, 3) arrays."""
    fovy_deg: float = 58.0

    @property
    def focal_px(self) -> float:
        """fx = fy [px]: 151.54 px for 58 degrees over 168 px."""
        return 0.5 * self.height_px / np.tan(np.deg2rad(self.fovy_deg) / 2)

    @property
    def pinhole(self) -> PinholeIntrinsics:
        """These intrinsics as a `PinholeIntrinsics`: principal point at the image centre, ((W-1)/2, (H-1)/2)."""
        f = self.focal_px
        return PinholeIntrinsics(
            self.width_px, self.height_px, f, f, (self.width_px - 1) / 2, (self.height_px - 1) / 2
        )

    def crop_from(self, sensor: PinholeIntrinsics) -> SensorCrop:
        """The crop of `sensor`'s frame that, resized to this camera's size, maps the sensor's principal point
        and focal lengths onto this camera's: window width fx * W / f and height fy * H / f (rounded to whole
        pixels), centred on the principal point. Whole pixels leave the two within 0.25 px anywhere in the
        image (0.16 px for `D405_COLOR`; see `SensorCrop.output_intrinsics`). Lens distortion is not corrected."""
        x0, w = _crop_axis(sensor.cx_px, sensor.fx_px, self.width_px, self.focal_px)
        y0, h = _crop_axis(sensor.cy_px, sensor.fy_px, self.height_px, self.focal_px)
        return SensorCrop(x0, y0, w, h, self.width_px, self.height_px, sensor.width_px, sensor.height_px)


def _crop_axis(c_px: float, f_sensor_px: float, n_out_px: int, f_out_px: float) -> tuple[int, int]:
    """(start, length) [px] of the whole-pixel window along one axis whose resize to `n_out_px` best maps a
    sensor (principal point `c_px`, focal `f_sensor_px`) onto a centred camera of focal `f_out_px`: of the
    floor/ceil neighbours of the exact window, the one with the least error at the image's two edges (the
    error is linear in the pixel, so its largest value is at an edge)."""
    length = f_sensor_px * n_out_px / f_out_px
    start = c_px + 0.5 - length / 2
    best, best_err = (0, 1), np.inf
    for n in {int(np.floor(length)), int(np.ceil(length))} - {0}:
        for x0 in {int(np.floor(start)), int(np.ceil(start))}:
            scale = n_out_px / n
            errs = []
            for u_out in (-0.5, n_out_px - 0.5):  # the image's edges, in output pixels
                u = (u_out + 0.5) / scale - 0.5 + x0  # sensor pixel that lands there
                errs.append(abs((u - c_px) * f_out_px / f_sensor_px + (n_out_px - 1) / 2 - u_out))
            if max(errs) < best_err:
                best, best_err = (x0, n), max(errs)
    return best


D405 = CameraIntrinsics()

D405_COLOR = PinholeIntrinsics(
    width_px=848, height_px=480, fx_px=426.564, fy_px=426.564, cx_px=434.611, cy_px=239.5
)
"""A real D405's colour stream at 848 x 480 (nominal): focal lengths and ppx as one unit's factory calibration
reports them (89.7 x 58.7 degrees), ppy at the frame centre. The RealSense capture reads each camera's own
intrinsics from the device; this is the emulated capture's and the tests' camera. `D405.crop_from(D405_COLOR)`
is the window x 120..749, y 4..475 (630 x 472 px) resized to 224 x 168."""


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """How the bimanual robot is assembled. Lengths in metres, angles in radians."""

    base_offset_y_m: float = 0.30
    """Each arm base sits at y = +-base_offset_y_m on the table's back edge (x = 0)."""
    hand_mount_z_m: float = 0.04
    """Hand wrist frame along the flange (link_6 +z): the flange face plus a 5 mm adapter plate."""
    hand_mount_yaw_rad: float = -np.pi / 2
    """Rotation of the hand about the flange axis; chosen so that the palms face down at the home pose."""
    yam_pro: bool = True
    """Apply the YAM Pro J4 40:1 motor (see module docstring). False gives the stock YAM."""
    translucent_arms: float | None = None
    """If set, alpha of every robot geom's colour (VR view). Rendering only: physics is unchanged."""
    top_camera_pos_m: tuple[float, float, float] = (-0.05, 0.0, 0.62)
    top_camera_target_m: tuple[float, float, float] = (0.42, 0.0, 0.0)


HOME_ARM_Q_RAD = np.array([-0.3, 0.37, 0.63, -0.39, -0.3, 0.0])
"""Left arm home pose (joint1..joint6); the right arm mirrors it. Wrists at about (0.14, +-0.28, 0.30) m,
fingers pointing forward and palms down, fingertips above and behind the workspace."""


def home_qpos() -> np.ndarray:
    """The 56-D home pose: arms at `HOME_ARM_Q_RAD`, hands open (all finger joints 0 clipped into range)."""
    q = np.zeros(joints.NUM_JOINTS)
    q[joints.LEFT_ARM] = HOME_ARM_Q_RAD
    q[joints.RIGHT_ARM] = joints.mirror_joints(q)[joints.RIGHT_ARM]
    return joints.clip_to_limits(q)


def _menagerie_spec(robot: str, entry: str) -> mujoco.MjSpec:
    try:
        import mujoco_menagerie
    except ImportError as e:  # pragma: no cover - declared dependency
        raise MenagerieModelError("spd-sim needs the `mujoco-menagerie` package") from e
    try:
        return mujoco_menagerie.get(robot).spec(entry)
    except Exception as e:
        root = os.environ.get("MENAGERIE_ROOT")
        where = f"MENAGERIE_ROOT={root}" if root else "the mujoco-menagerie cache (downloads on first use)"
        raise MenagerieModelError(f"could not load Menagerie model {robot}/{entry} from {where}: {e}") from e


def _reset_child_options(spec: mujoco.MjSpec) -> None:
    """Give a child spec default options so `attach` has nothing to reconcile; the assembled model sets them."""
    spec.option.impratio = 1.0
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER


def _arm_spec(config: RobotConfig) -> mujoco.MjSpec:
    spec = _menagerie_spec(YAM_ROBOT, YAM_ENTRY)
    for body in list(spec.bodies):
        if body.name in ("link_left_finger", "link_right_finger"):
            spec.delete(body)
    for eq in list(spec.equalities):  # the gripper's finger coupling
        spec.delete(eq)
    for act in list(spec.actuators):
        if act.name == "gripper":
            spec.delete(act)
    for element in (*spec.keys, *spec.lights):
        spec.delete(element)
    # Gripper rails on the flange (capsules at y = +-0.039) go with the gripper; the flange disc stays.
    link6 = spec.body("link_6")
    for geom in list(link6.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_CAPSULE and abs(geom.pos[1]) > 0.03:
            spec.delete(geom)
    if config.yam_pro:
        _apply_motor(spec, "joint4", DM4340)
    _reset_child_options(spec)
    return spec


def _apply_motor(spec: mujoco.MjSpec, joint_name: str, motor: MotorClass) -> None:
    joint = spec.joint(joint_name)
    joint.armature = motor.armature_kgm2
    joint.frictionloss = motor.frictionloss_nm
    joint.damping[0] = motor.damping_nm_s_per_rad
    act = spec.actuator(joint_name)
    act.forcerange = [-motor.force_limit_nm, motor.force_limit_nm]
    act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    # Position actuator: force = kp * (ctrl - q) - kv * qdot.
    act.gainprm[0] = motor.kp_nm_per_rad
    act.biasprm[1] = -motor.kp_nm_per_rad
    act.biasprm[2] = -motor.kv_nm_s_per_rad


def _hand_spec(side: str) -> mujoco.MjSpec:
    spec = _menagerie_spec(HAND_ROBOT, f"{side}_hand")
    for element in (*spec.keys, *spec.lights):
        spec.delete(element)
    # The arm follower compensates the hand's weight (PD + gravity feed-forward on the real robot); MuJoCo's
    # gravcomp does the same in sim, for the hand as payload and for the fingers' own weight.
    for body in spec.bodies:
        if body.name != "world":
            body.gravcomp = 1.0
    _reset_child_options(spec)
    return spec


def _canonical_name(name: str) -> str:
    """`lh_left_thumb_CMC_FE` -> `left_thumb_CMC_FE`; `lh_wrist_site` -> `left_wrist_site`."""
    for side in joints.SIDES:
        tmp = f"{side[0]}h_"
        if name.startswith(tmp + side + "_"):
            return name[len(tmp) :]
        if name.startswith(tmp):
            return f"{side}_" + name[len(tmp) :]
    return name


def add_robot(spec: mujoco.MjSpec, config: RobotConfig = RobotConfig()) -> None:
    """Attach both arms with their hands, the wrist and top cameras, into `spec` (in place).

    Elements get the canonical names of `spd_sim.joints`; actuators come out in the canonical 56-D order.
    """
    for side in joints.SIDES:
        y = config.base_offset_y_m if side == "left" else -config.base_offset_y_m
        frame = spec.worldbody.add_frame(pos=[0.0, y, 0.0])
        spec.attach(_arm_spec(config), frame=frame, prefix=f"{side}_")
        link6 = spec.body(f"{side}_link_6")
        c, s = np.cos(config.hand_mount_yaw_rad / 2), np.sin(config.hand_mount_yaw_rad / 2)
        mount = link6.add_site(
            name=f"{side}_hand_mount", pos=[0.0, 0.0, config.hand_mount_z_m], quat=[c, 0.0, 0.0, s], group=5
        )
        # A temporary prefix keeps the two hands' assets and classes apart; names are canonicalised below.
        spec.attach(_hand_spec(side), site=mount, prefix=f"{side[0]}h_")

    for collection in (spec.bodies, spec.joints, spec.sites, spec.actuators, spec.geoms):
        for element in collection:
            if element.name:
                element.name = _canonical_name(element.name)
    for act in spec.actuators:
        act.target = _canonical_name(act.target)
    for exclude in spec.excludes:
        exclude.bodyname1 = _canonical_name(exclude.bodyname1)
        exclude.bodyname2 = _canonical_name(exclude.bodyname2)

    _add_cameras(spec, config)
    if config.translucent_arms is not None:
        set_robot_alpha(spec, config.translucent_arms)


def _add_cameras(spec: mujoco.MjSpec, config: RobotConfig) -> None:
    pos = np.array(config.top_camera_pos_m)
    target = np.array(config.top_camera_target_m)
    spec.worldbody.add_camera(
        name="top",
        pos=pos,
        quat=_look_at_quat(pos, target),
        fovy=D405.fovy_deg,
        resolution=[D405.width_px, D405.height_px],
    )
    for side in joints.SIDES:
        palm = spec.body(PALM_BODIES[side])
        # Ulnar side = the pinky side of the palm (-y in the right hand's frame, +y in the left's): 2 cm beyond
        # the pinky edge at the wrist, looking past the fingers towards the palm side (the workspace when the
        # palms face down); the fingertips show at the top of the image, as on the real D405 mount.
        ulnar_y = -0.065 if side == "right" else 0.065
        eye = np.array([-0.01, ulnar_y, 0.0])
        look = np.array([0.16, 0.0, 0.20])
        palm.add_camera(
            name=f"{side}_wrist",
            pos=eye,
            quat=_look_at_quat(eye, look, up=np.array([-1.0, 0.0, 0.0])),
            fovy=D405.fovy_deg,
            resolution=[D405.width_px, D405.height_px],
        )


def _look_at_quat(eye: np.ndarray, target: np.ndarray, up: np.ndarray | None = None) -> np.ndarray:
    """MuJoCo camera quaternion (w, x, y, z): the camera looks along its -z, +y up in the image."""
    up = np.array([0.0, 0.0, 1.0]) if up is None else up
    forward = target - eye
    forward /= np.linalg.norm(forward)
    z_axis = -forward
    x_axis = np.cross(up, z_axis)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(z_axis, x_axis)
    mat = np.stack([x_axis, y_axis, z_axis], axis=1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.flatten())
    return quat


def robot_geom_filter(name: str) -> bool:
    """True for names of robot elements (both arms and hands)."""
    return name.startswith(("left_", "right_"))


def set_robot_alpha(spec: mujoco.MjSpec, alpha: float) -> None:
    """Make every robot geom translucent (VR view). Changes rgba only, never physics."""
    if not 0.0 <= alpha <= 1.0:
        raise InvalidInputError(f"alpha must be within [0, 1], got {alpha}")
    for geom in spec.geoms:
        body = geom.parent
        if body is not None and robot_geom_filter(body.name):
            geom.rgba = [geom.rgba[0], geom.rgba[1], geom.rgba[2], alpha]
            if geom.material:
                geom.material = ""  # rgba applies only without a material


def robot_spec(config: RobotConfig = RobotConfig()) -> mujoco.MjSpec:
    """A spec holding only the robot (no table, no objects), with SPD's physics options."""
    from spd_sim._physics import apply_physics_options

    spec = mujoco.MjSpec()
    spec.modelname = "spd_bimanual"
    add_robot(spec, config)
    apply_physics_options(spec)
    return spec


def robot_model(config: RobotConfig = RobotConfig()) -> mujoco.MjModel:
    """The compiled robot alone; see `robot_spec`."""
    return robot_spec(config).compile()


def actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """Actuator ids of the 56 joints in canonical order (raises if the model lacks one)."""
    return np.array([_named_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in joints.JOINT_NAMES])


def joint_qpos_adr(model: mujoco.MjModel) -> np.ndarray:
    """qpos addresses of the 56 joints in canonical order."""
    ids = [_named_id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joints.JOINT_NAMES]
    return model.jnt_qposadr[ids].copy()


def joint_dof_adr(model: mujoco.MjModel) -> np.ndarray:
    """qvel addresses of the 56 joints in canonical order."""
    ids = [_named_id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in joints.JOINT_NAMES]
    return model.jnt_dofadr[ids].copy()


def _named_id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise MenagerieModelError(f"model has no {obj.name[6:].lower()} named {name!r}")
    return i
