"""Differential IK of both arms with mink: a frame task on each wrist site, posture, joint and velocity limits.

Per tick (`WristIK.step`) each arm runs `iterations_per_tick` QP iterations (4 by default) of
`dt_s / iterations_per_tick` each, so the velocity limit bounds the whole tick's motion:
`|q[t] - q[t-1]| <= max_velocity_rad_s * dt_s` per joint. Outputs are clipped into `spd_sim.joints`
limits as a last guard (mink's `ConfigurationLimit` already keeps them inside).

Two model layouts, the same tasks (`spd bench retarget` measures both):
    * `"per_arm"` (default): one kinematic sub-model per arm (arm links + palm, the wrist site; no fingers, no
      geoms), nv = 6. Each QP is 6 x 6.
    * `"full"`: `spd_sim.robot_model()` with all 56 dofs in one QP; the hand dofs are frozen by a zero velocity
      limit. Same solution, larger QP and Jacobians.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import mink
import mujoco
import numpy as np

from spd_retarget._diff_ik import BoxLimits, DiffIK
from spd_retarget._errors import InvalidInputError, check_choice
from spd_retarget._quaternion import mat_from_wxyz, normalized_wxyz, wxyz_from_mat
from spd_sim import HOME_ARM_Q_RAD, WRIST_SITES, RobotConfig, joints, robot_spec
from spd_sim.rates import CONTROL_DT_S

WristModel = Literal["per_arm", "full"]
WRIST_MODELS: tuple[str, ...] = ("per_arm", "full")


@dataclasses.dataclass(frozen=True)
class WristIKConfig:
    """Wrist IK settings. Costs are mink task costs: position per [m], orientation per [rad], posture per [rad]."""

    model: WristModel = "per_arm"
    qp_path: str = "lean"
    """`"lean"` (mink tasks, limits as daqp bounds) or `"mink"` (plain `mink.solve_ik` with `solver`)."""
    solver: str = "daqp"
    iterations_per_tick: int = 4
    dt_s: float = CONTROL_DT_S
    position_cost: float = 1.0
    orientation_cost: float = 0.5
    """0.5 per rad ~ 1 per 2 m of lever: a 1 degree error costs like ~9 mm, so neither term dominates."""
    posture_cost: float = 1e-4
    """Small: it only resolves redundancy and singularities; at 1e-4 it biases the converged pose < 0.1 mm."""
    lm_damping: float = 1e-4
    """Levenberg-Marquardt damping of the frame task: keeps steps bounded near singularities."""
    max_velocity_rad_s: tuple[float, ...] = (3.0, 3.0, 3.0, 4.0, 4.0, 4.0)
    """Per arm joint (joint1..joint6). Below the DM4340/DM4310 no-load speeds; the follower's own limit is lower."""
    posture_q_rad: tuple[float, ...] = tuple(HOME_ARM_Q_RAD)
    """Left-arm posture target; the right arm uses its mirror (`spd_sim.joints.mirror_joints`)."""


def _side_arm_posture(side: str, config: WristIKConfig) -> np.ndarray:
    q = np.zeros(joints.NUM_JOINTS)
    q[joints.LEFT_ARM] = config.posture_q_rad
    q[joints.RIGHT_ARM] = joints.mirror_joints(q)[joints.RIGHT_ARM]
    return q[joints.arm_slice(side)]


def arm_submodel(side: str, robot: RobotConfig = RobotConfig()) -> mujoco.MjModel:
    """Kinematic model of one arm: its links and palm (with the wrist site), no fingers, no geoms.

    Built from `spd_sim.robot_spec` by deletion, so the kinematic chain is exactly the robot's.
    """
    check_choice("side", side, joints.SIDES)
    spec = robot_spec(robot)
    other = "right" if side == "left" else "left"
    spec.delete(spec.body(f"{other}_arm"))
    palm = spec.body(f"{side}_hand_C_MC")
    for child in list(palm.bodies):
        spec.delete(child)
    for geom in list(spec.geoms):
        spec.delete(geom)
    for cam in list(spec.cameras):
        spec.delete(cam)
    keep_joints = {f"{side}_{n}" for n in joints.ARM_JOINTS}
    for act in list(spec.actuators):
        if act.target not in keep_joints:
            spec.delete(act)
    body_names = {b.name for b in spec.bodies}
    for ex in list(spec.excludes):
        if ex.bodyname1 not in body_names or ex.bodyname2 not in body_names:
            spec.delete(ex)
    for sensor in list(spec.sensors):
        spec.delete(sensor)
    return spec.compile()


class _ArmProblem:
    """mink configuration, tasks and limits of one QP (one arm, or both arms on the full model)."""

    def __init__(self, model: mujoco.MjModel, sides: tuple[str, ...], config: WristIKConfig):
        self.model = model
        self.sides = sides
        self.configuration = mink.Configuration(model)
        self.q_adr = {
            s: np.array([model.jnt_qposadr[model.joint(f"{s}_{n}").id] for n in joints.ARM_JOINTS])
            for s in sides
        }
        self.frame_tasks = {
            s: mink.FrameTask(
                WRIST_SITES[s],
                "site",
                position_cost=config.position_cost,
                orientation_cost=config.orientation_cost,
                lm_damping=config.lm_damping,
            )
            for s in sides
        }
        q0 = np.zeros(model.nq)
        for s in sides:
            q0[self.q_adr[s]] = _side_arm_posture(s, config)
        v_max = np.zeros(model.nv)  # hand dofs on the full model stay 0: frozen
        for s in sides:
            for n, v in zip(joints.ARM_JOINTS, config.max_velocity_rad_s, strict=True):
                v_max[model.jnt_dofadr[model.joint(f"{s}_{n}").id]] = v
        limits = BoxLimits(
            q_lower_rad=model.jnt_range[:, 0].copy(),
            q_upper_rad=model.jnt_range[:, 1].copy(),
            v_max_rad_s=v_max,
        )
        self.ik = DiffIK(
            self.configuration,
            list(self.frame_tasks.values()),
            limits,
            qp_path=config.qp_path,
            solver=config.solver,
            posture_cost=config.posture_cost,
            posture_q_rad=q0,
        )
        self.site_ids = {s: model.site(WRIST_SITES[s]).id for s in sides}


class WristIK:
    """Both arms' wrist IK. State: the last commanded arm joints (6 per side), which each tick starts from."""

    def __init__(self, config: WristIKConfig = WristIKConfig(), robot: RobotConfig = RobotConfig()):
        check_choice("wrist IK model", config.model, WRIST_MODELS)
        if config.iterations_per_tick < 1:
            raise InvalidInputError(f"iterations_per_tick must be >= 1, got {config.iterations_per_tick}")
        if len(config.max_velocity_rad_s) != joints.NUM_ARM_JOINTS:
            raise InvalidInputError(
                f"max_velocity_rad_s needs {joints.NUM_ARM_JOINTS} values, got {len(config.max_velocity_rad_s)}"
            )
        self.config = config
        if config.model == "per_arm":
            self._problems = [_ArmProblem(arm_submodel(s, robot), (s,), config) for s in joints.SIDES]
        else:
            from spd_sim import robot_model

            self._problems = [_ArmProblem(robot_model(robot), joints.SIDES, config)]
        self._problem_of = {s: p for p in self._problems for s in p.sides}
        self._limits_rad = {s: joints.JOINT_LIMITS_RAD[joints.arm_slice(s)] for s in joints.SIDES}
        self.max_step_rad = np.asarray(config.max_velocity_rad_s) * config.dt_s
        self.reset({s: _side_arm_posture(s, config) for s in joints.SIDES})

    def reset(self, q_arm_rad: dict[str, np.ndarray]) -> None:
        """Set the arm joints (6,) per side [rad], e.g. from the measured robot state."""
        for side, q in q_arm_rad.items():
            check_choice("side", side, joints.SIDES)
            q = np.asarray(q, dtype=np.float64)
            if q.shape != (joints.NUM_ARM_JOINTS,) or not np.all(np.isfinite(q)):
                raise InvalidInputError(f"q_arm_rad[{side!r}] must be finite with shape (6,), got {q.shape}")
            lo, hi = self._limits_rad[side].T
            p = self._problem_of[side]
            qpos = p.configuration.q.copy()
            qpos[p.q_adr[side]] = np.clip(q, lo, hi)
            p.configuration.update(qpos)

    def q_arm_rad(self, side: str) -> np.ndarray:
        """The current arm command (6,) [rad] of one side."""
        check_choice("side", side, joints.SIDES)
        p = self._problem_of[side]
        return p.configuration.q[p.q_adr[side]].copy()

    def wrist_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics of the current command: (`p_world_wrist` (3,) [m], `wxyz_world_wrist` (4,))."""
        check_choice("side", side, joints.SIDES)
        p = self._problem_of[side]
        d = p.configuration.data
        sid = p.site_ids[side]
        return d.site_xpos[sid].copy(), wxyz_from_mat(d.site_xmat[sid].reshape(3, 3))

    def step(self, targets: dict[str, tuple[np.ndarray, np.ndarray] | None]) -> dict[str, np.ndarray]:
        """One control tick. `targets[side] = (p_world_wrist (3,) [m], wxyz_world_wrist (4,))`, or None to hold.

        Returns the new arm command (6,) [rad] per side.
        """
        cfg = self.config
        for problem in self._problems:
            active = []
            for side in problem.sides:
                target = targets.get(side)
                if target is None:
                    continue
                pos, quat = target
                pos = np.asarray(pos, dtype=np.float64)
                if pos.shape != (3,) or not np.all(np.isfinite(pos)):
                    raise InvalidInputError(f"target position of {side!r} must be finite with shape (3,)")
                quat = normalized_wxyz(quat, f"target wxyz of {side!r}")
                problem.frame_tasks[side].set_target(
                    mink.SE3.from_rotation_and_translation(mink.SO3(quat), pos)
                )
                active.append(side)
            if not active:
                continue
            held = [s for s in problem.sides if s not in active]
            if held:  # a held arm on the full model: target = its current pose
                for s in held:
                    problem.frame_tasks[s].set_target_from_configuration(problem.configuration)
            problem.ik.iterate(cfg.iterations_per_tick, cfg.dt_s)
        out = {}
        for side in joints.SIDES:
            p = self._problem_of[side]
            q = p.configuration.q
            lo, hi = self._limits_rad[side].T
            clipped = np.clip(q[p.q_adr[side]], lo, hi)
            if not np.array_equal(clipped, q[p.q_adr[side]]):
                q = q.copy()
                q[p.q_adr[side]] = clipped
                p.configuration.update(q)
            out[side] = clipped.copy()
        return out


def pose_error(
    p_a: np.ndarray, wxyz_a: np.ndarray, p_b: np.ndarray, wxyz_b: np.ndarray
) -> tuple[float, float]:
    """(position error [m], rotation error [rad]) between two poses."""
    R = mat_from_wxyz(wxyz_a).T @ mat_from_wxyz(wxyz_b)
    angle = float(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)))
    return float(np.linalg.norm(np.asarray(p_a) - np.asarray(p_b))), angle
