"""A built scene: the robot, the table and a scene's objects compiled into one model, plus its live data.

Frames as in `spd_sim._robot`: table top at z = 0, the arms face +x, +y is the robot's left.
`Scene.step(command_rad)` is the 60 Hz control tick: it writes the 56 position targets and runs
`SUBSTEPS_PER_CONTROL` (8) physics steps at 480 Hz. With `SceneConfig.actuation` set, an `Actuation`
(`spd_sim._actuation`) turns the command into torques on the arms (and targets on the hands) instead.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import mujoco
import numpy as np

from spd_sim import joints
from spd_sim._actuation import Actuation, ActuationFactory, torque_driven_arms
from spd_sim._errors import InvalidInputError
from spd_sim._physics import DEFAULT_PHYSICS, PhysicsOptions, apply_physics_options
from spd_sim._robot import RobotConfig, add_robot, home_qpos, joint_dof_adr, joint_qpos_adr
from spd_sim._sampling import Sampler
from spd_sim._target_domain import TargetDomain, TargetSampler, apply_target_domain, scene_domain
from spd_sim.rates import SUBSTEPS_PER_CONTROL

TABLE_SIZE_M = (0.45, 0.75, 0.02)
"""Table half-extents (x, y, z); its top is the plane z = 0."""
TABLE_CENTER_X_M = 0.40
WORKSPACE_X_M = (0.22, 0.62)
"""Where objects go: reachable by both hands, in front of the bases."""
WORKSPACE_Y_M = (-0.32, 0.32)


@dataclasses.dataclass(frozen=True)
class SceneObject:
    """One manipulable (or fixed) object instance. `body` is its MuJoCo body name; `instance_id` >= 1
    numbers objects for segmentation masks (0 = background, robot and table get their own ids there)."""

    body: str
    kind: str
    instance_id: int
    free: bool = True


SceneBuilder = Callable[[mujoco.MjSpec, Sampler, dict], list[SceneObject]]
"""Adds a scene's objects to `spec`, drawing every random value from the sampler; `options` are the
task's layout choices (e.g. {"layout": "tower"}). Returns the objects it added."""


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    robot: RobotConfig = RobotConfig()
    physics: PhysicsOptions = DEFAULT_PHYSICS
    domain: TargetDomain | None = None
    """None: the source (pre-training) domain. A `TargetDomain`: objects, colours, lighting and camera poses
    of the target domain, every value drawn through the scene's sampler (`spd_sim._target_domain`)."""
    actuation: ActuationFactory | None = None
    """None: the model's ideal position servos. Else `scene -> Actuation` (e.g. `spd_hw.FollowerActuation`):
    the arms become torque-driven and carry their weight (`spd_sim._actuation`)."""


def add_table(spec: mujoco.MjSpec, sampler: Sampler | None = None) -> None:
    """The table (a static box with its top at z = 0), a floor, lights and materials."""
    friction = 0.8 if sampler is None else sampler.uniform("table/friction", 0.6, 1.0)
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(TABLE_SIZE_M),
        pos=[TABLE_CENTER_X_M, 0.0, -TABLE_SIZE_M[2]],
        rgba=[0.55, 0.45, 0.35, 1.0],
        friction=[friction, 0.005, 0.0001],
    )
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[1.2, 1.2, 0.1],
        pos=[0.0, 0.0, -0.75],
        rgba=[0.3, 0.3, 0.32, 1.0],
        contype=0,
        conaffinity=0,
    )
    spec.worldbody.add_light(name="key", pos=[0.3, 0.0, 1.6], dir=[0.0, 0.0, -1.0], diffuse=[0.7, 0.7, 0.7])
    spec.worldbody.add_light(
        name="fill", pos=[1.2, 0.6, 1.0], dir=[-0.6, -0.3, -0.7], diffuse=[0.3, 0.3, 0.3]
    )
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]


class Scene:
    """A compiled scene with its data, built by `spd_sim.build_scene` or `spd_sim.reset_task`."""

    def __init__(
        self,
        name: str,
        spec: mujoco.MjSpec,
        model: mujoco.MjModel,
        objects: list[SceneObject],
        actuation: ActuationFactory | None = None,
    ):
        self.name = name
        self.spec = spec
        self.model = model
        self.data = mujoco.MjData(model)
        self.objects = objects
        self.qpos_adr = joint_qpos_adr(model)
        """(56,) qpos addresses of the robot joints in canonical order."""
        self.dof_adr = joint_dof_adr(model)
        arm_roots = [
            mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{side}_arm") for side in joints.SIDES
        ]
        self.robot_root_ids = np.array(arm_roots, dtype=np.int64)
        """Root bodies of the two arms: a body is part of the robot iff `model.body_rootid` is one of them."""
        self.robot_body_ids = np.flatnonzero(np.isin(model.body_rootid, self.robot_root_ids))
        self.object_body_ids = np.array(
            [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, o.body) for o in objects], dtype=np.int64
        )
        self.actuation: Actuation | None = None
        """What turns commands into actuator inputs (None: `data.ctrl[:56]` = the targets)."""
        if actuation is not None:
            self.actuation = actuation(self)
        self.reset()
        self.initial_state = self.get_state()

    def reset(self) -> None:
        """Initial state: robot at home with matching position targets, objects where the builder put them."""
        mujoco.mj_resetData(self.model, self.data)
        q = home_qpos()
        self.data.qpos[self.qpos_adr] = q
        self.data.ctrl[: joints.NUM_JOINTS] = q
        if self.actuation is not None:
            self.actuation.reset(self)
        mujoco.mj_forward(self.model, self.data)

    def get_state(self) -> np.ndarray:
        """Full integration state (`mjSTATE_INTEGRATION`): enough to continue the simulation bit-exactly."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def set_state(self, state: np.ndarray) -> None:
        mujoco.mj_setState(
            self.model, self.data, np.asarray(state, dtype=np.float64), mujoco.mjtState.mjSTATE_INTEGRATION
        )
        if self.actuation is not None:
            self.actuation.reset(self)
        mujoco.mj_forward(self.model, self.data)

    @property
    def qpos_robot(self) -> np.ndarray:
        """(56,) robot joint positions [rad] in canonical order (a copy)."""
        return self.data.qpos[self.qpos_adr].copy()

    def step(self, command_rad: np.ndarray | None = None, substeps: int = SUBSTEPS_PER_CONTROL) -> None:
        """One control tick: set the 56 position targets (clamped to joint limits), then `substeps` steps; with
        an actuation, hand it the clamped targets and let it write `data.ctrl` before each step."""
        if command_rad is not None:
            command_rad = np.asarray(command_rad, dtype=np.float64)
            if command_rad.shape != (joints.NUM_JOINTS,):
                raise InvalidInputError(
                    f"command must have shape ({joints.NUM_JOINTS},), got {command_rad.shape}"
                )
            if not np.all(np.isfinite(command_rad)):
                raise InvalidInputError(
                    "command contains NaN or inf: every joint target must be finite [rad]"
                )
            if self.actuation is None:
                self.data.ctrl[: joints.NUM_JOINTS] = joints.clip_to_limits(command_rad)
            else:
                self.actuation.set_command(joints.clip_to_limits(command_rad))
        if self.actuation is None:
            mujoco.mj_step(self.model, self.data, nstep=substeps)
            return
        for _ in range(substeps):
            self.actuation.apply(self)
            mujoco.mj_step(self.model, self.data)

    def object_positions(self) -> np.ndarray:
        """(n_objects, 3) object body positions in the world frame [m]."""
        return self.data.xpos[self.object_body_ids].copy()

    def object(self, body: str) -> SceneObject:
        for o in self.objects:
            if o.body == body:
                return o
        from spd_sim._errors import UnknownNameError

        raise UnknownNameError("object", body, [o.body for o in self.objects])

    def place_object(self, body: str, pos_m: np.ndarray, quat_wxyz: np.ndarray | None = None) -> None:
        """Teleport the free object `body` to `pos_m` (3,) [m] in the world frame, with orientation `quat_wxyz`
        (4,) (None: keep it), at rest (its 6 velocities zeroed), then recompute positions and contacts
        (`mj_forward`). For setting up a situation by hand: a test, a debugging session, a scripted reset."""
        self.object(body)  # names the scene's objects when `body` is not one
        m = self.model
        joint = m.body_jntadr[m.body(body).id]
        if joint < 0 or m.jnt_type[joint] != mujoco.mjtJoint.mjJNT_FREE:
            raise InvalidInputError(f"object {body!r} has no free joint: it cannot be placed")
        pos = np.asarray(pos_m, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise InvalidInputError(f"pos_m must be 3 finite values [m], got {pos_m!r}")
        adr, dof = m.jnt_qposadr[joint], m.jnt_dofadr[joint]
        self.data.qpos[adr : adr + 3] = pos
        if quat_wxyz is not None:
            quat = np.asarray(quat_wxyz, dtype=np.float64)
            norm = float(np.linalg.norm(quat)) if quat.shape == (4,) else 0.0
            if not np.isfinite(norm) or norm < 1e-9:
                raise InvalidInputError(f"quat_wxyz must be 4 finite values, not all 0, got {quat_wxyz!r}")
            self.data.qpos[adr + 3 : adr + 7] = quat / norm
        self.data.qvel[dof : dof + 6] = 0.0
        mujoco.mj_forward(m, self.data)


def compile_scene(
    name: str,
    builder: SceneBuilder,
    sampler: Sampler,
    options: dict | None = None,
    config: SceneConfig = SceneConfig(),
) -> Scene:
    """Assemble robot + table + the builder's objects, apply physics options, compile."""
    spec = mujoco.MjSpec()
    spec.modelname = f"spd_{name}"
    spec.compiler.degree = False
    add_table(spec, sampler)
    add_robot(spec, config.robot)
    domain = scene_domain(config.domain, sampler)
    builder_sampler = sampler if domain is None else TargetSampler(sampler, domain)
    objects = builder(spec, builder_sampler, dict(options or {}))
    if domain is not None:
        apply_target_domain(spec, sampler, objects, domain)
    apply_physics_options(spec, config.physics)
    if config.actuation is not None:
        torque_driven_arms(spec)
    model = spec.compile()
    return Scene(name, spec, model, objects, actuation=config.actuation)
