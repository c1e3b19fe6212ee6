"""A one-arm MuJoCo model (arm + its hand as payload) built from spd-sim's robot, and its gravity torques.

`arm_model(side)` takes `spd_sim.robot_spec()`, deletes the other side, deletes this arm's six position
actuators (the arm is torque-driven: by the emulated motors, or nothing) and turns gravity compensation off
on every body of this side, so the arm carries the full weight of its links and of the hand, as the real
arm does. The hand keeps its position actuators (its fingers hold their pose).

`ArmDynamics.gravity_nm(q)` is the joint torque that holds the arm still at q: MuJoCo's bias force
(`mj_rne` with zero velocity and acceleration) on this model, hand payload included.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

import spd_sim
from spd_hw._errors import ConfigError
from spd_sim import joints


@dataclasses.dataclass(frozen=True)
class ArmModel:
    """`model` plus the (6,) qpos/dof addresses of the arm joints and (22,) of the hand joints."""

    side: str
    model: mujoco.MjModel
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    hand_qpos_adr: np.ndarray
    hand_actuator_ids: np.ndarray


def arm_model(side: str) -> ArmModel:
    if side not in joints.SIDES:
        raise ConfigError(f"unknown side {side!r}; choose one of {joints.SIDES}")
    other = "right" if side == "left" else "left"
    spec = spd_sim.robot_spec()
    for act in list(spec.actuators):
        if act.name.startswith(f"{other}_") or act.name in {f"{side}_{j}" for j in joints.ARM_JOINTS}:
            spec.delete(act)
    spec.delete(spec.body(f"{other}_arm"))
    for body in spec.bodies:
        if body.name.startswith(f"{side}_"):
            body.gravcomp = 0.0
    model = spec.compile()
    jid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
    arm_ids = [jid(f"{side}_{n}") for n in joints.ARM_JOINTS]
    hand_ids = [jid(f"{side}_{n}") for n in joints.HAND_JOINTS]
    act_ids = [
        mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_{n}") for n in joints.HAND_JOINTS
    ]
    return ArmModel(
        side=side,
        model=model,
        arm_qpos_adr=model.jnt_qposadr[arm_ids].copy(),
        arm_dof_adr=model.jnt_dofadr[arm_ids].copy(),
        hand_qpos_adr=model.jnt_qposadr[hand_ids].copy(),
        hand_actuator_ids=np.array(act_ids),
    )


def home_arm_q_rad(side: str) -> np.ndarray:
    """The 6-D home pose of one arm (from `spd_sim.home_qpos`)."""
    return spd_sim.home_qpos()[joints.arm_slice(side)].copy()


class ArmDynamics:
    """Inverse dynamics on an `ArmModel` (its own MjData; not thread-safe)."""

    def __init__(self, arm: ArmModel):
        self.arm = arm
        self.data = mujoco.MjData(arm.model)
        self._res = np.zeros(arm.model.nv)
        home = spd_sim.home_qpos()
        self.data.qpos[arm.hand_qpos_adr] = home[joints.hand_slice(arm.side)]

    def set_hand_q(self, q_hand_rad: np.ndarray) -> None:
        """Use the hand's current finger pose (22,) for the payload's mass distribution."""
        self.data.qpos[self.arm.hand_qpos_adr] = q_hand_rad

    def gravity_nm(self, q_rad: np.ndarray) -> np.ndarray:
        """(6,) joint torques [Nm] that hold the arm at `q_rad` against gravity (hand payload included)."""
        d = self.data
        d.qpos[self.arm.arm_qpos_adr] = q_rad
        d.qvel[:] = 0.0
        mujoco.mj_kinematics(self.arm.model, d)
        mujoco.mj_comPos(self.arm.model, d)
        mujoco.mj_rne(self.arm.model, d, 0, self._res)
        return self._res[self.arm.arm_dof_adr].copy()
