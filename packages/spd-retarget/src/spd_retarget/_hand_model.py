"""Fixed-base Sharpa Wave hand models for hand IK, built from Menagerie's `sharpa_wave` with MjSpec.

The hand's root body (`{side}_hand_C_MC`) sits at the world origin with identity orientation and its
`wrist_site` is at the body origin, so in these models world coordinates *are* the robot palm frame
(`spd_sim.WRIST_SITES`: origin at the palm base, +z along the fingers, +x out of the palm (volar) for both
hands; +y towards the thumb on the right hand and towards the little finger on the left).

    * `kinematic_hand_model(side)`: joints and fingertip sites only (geoms, actuators, contacts removed);
      mj_kinematics on it is cheap. Used by the mink fingertip IK and for forward kinematics.
    * `mocap_hand_model(side)`: the same chain plus five mocap bodies, each holding a site that a `connect`
      equality ties to one fingertip site; no contacts, no gravity, no actuators, joint damping for a
      quasi-static response. Stepping it pulls the fingertips onto the mocap targets.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from spd_retarget._errors import SpdRetargetError, check_choice
from spd_sim import MenagerieModelError, joints

HAND_ROBOT = "sharpa_wave"
TIP_TARGET_BODIES: tuple[str, ...] = tuple(f"{f}_tip_target" for f in joints.FINGERS)


def fingertip_site_names(side: str) -> tuple[str, ...]:
    """Menagerie fingertip site names of one hand, thumb..pinky (= `spd_sim.FINGERTIP_SITES[side]`)."""
    return tuple(f"{side}_{f}_fingertip" for f in joints.FINGERS)


def hand_spec(side: str) -> mujoco.MjSpec:
    """Menagerie's fixed-base hand of `side`, keyframes and lights removed."""
    check_choice("side", side, joints.SIDES)
    try:
        import mujoco_menagerie

        spec = mujoco_menagerie.get(HAND_ROBOT).spec(f"{side}_hand")
    except Exception as e:
        raise SpdRetargetError(
            f"could not load Menagerie {HAND_ROBOT}/{side}_hand (set MENAGERIE_ROOT?): {e}"
        ) from e
    for element in (*spec.keys, *spec.lights):
        spec.delete(element)
    return spec


def _strip_to_kinematics(spec: mujoco.MjSpec) -> None:
    for element in (*spec.geoms, *spec.actuators, *spec.excludes, *spec.sensors, *spec.cameras):
        spec.delete(element)
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(
        mujoco.mjtDisableBit.mjDSBL_GRAVITY
    )


def kinematic_hand_model(side: str) -> mujoco.MjModel:
    """Joints and sites of one hand; see the module docstring."""
    spec = hand_spec(side)
    _strip_to_kinematics(spec)
    return spec.compile()


@dataclasses.dataclass(frozen=True)
class MocapHandConfig:
    """Dynamics of the mocap hand. The defaults settle a 2 cm fingertip step to 1.8 mm in 8 steps, 0.5 mm in 12."""

    timestep_s: float = 0.004
    joint_damping_nm_s_per_rad: float = 0.02
    """Overdamped fingers: the equality force drags each finger, damping removes ringing."""
    armature_kgm2: float = 2e-4
    equality_solref: tuple[float, float] = (0.004, 1.0)
    """(time constant [s], damping ratio) of the connect constraints; stiff and critically damped."""


def mocap_hand_model(side: str, config: MocapHandConfig = MocapHandConfig()) -> mujoco.MjModel:
    """The hand plus five mocap fingertip targets welded to the fingertips by `connect` equalities."""
    spec = hand_spec(side)
    _strip_to_kinematics(spec)
    spec.option.timestep = config.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for joint in spec.joints:
        joint.damping[0] = config.joint_damping_nm_s_per_rad
        joint.armature = config.armature_kgm2
        joint.frictionloss = 0.0
    for finger, tip_site in zip(joints.FINGERS, fingertip_site_names(side), strict=True):
        body = spec.worldbody.add_body(name=f"{finger}_tip_target", mocap=True)
        body.add_site(name=f"{finger}_tip_target_site", size=[0.004, 0.004, 0.004], group=4)
        eq = spec.add_equality(
            type=mujoco.mjtEq.mjEQ_CONNECT,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            name1=f"{finger}_tip_target_site",
            name2=tip_site,
        )
        eq.solref = list(config.equality_solref)
    return spec.compile()


def hand_qpos_adr(model: mujoco.MjModel, side: str) -> np.ndarray:
    """qpos addresses (22,) of the hand joints of `side` in `spd_sim.joints.HAND_JOINTS` order."""
    check_choice("side", side, joints.SIDES)
    adr = []
    for name in joints.HAND_JOINTS:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_{name}")
        if jid < 0:
            raise MenagerieModelError(f"hand model has no joint {side}_{name}")
        adr.append(model.jnt_qposadr[jid])
    return np.array(adr)


def hand_limits_rad(side: str) -> np.ndarray:
    """(22, 2) lower/upper joint limits [rad] of one hand, from `spd_sim.joints.JOINT_LIMITS_RAD`."""
    return joints.JOINT_LIMITS_RAD[joints.hand_slice(side)]


class HandKinematics:
    """Forward kinematics of one hand: joint angles (22,) -> fingertip positions (5, 3) in the palm frame [m]."""

    def __init__(self, side: str):
        self.side = side
        self.model = kinematic_hand_model(side)
        self.data = mujoco.MjData(self.model)
        self.qpos_adr = hand_qpos_adr(self.model, side)
        self.tip_ids = np.array([self.model.site(n).id for n in fingertip_site_names(side)])

    def fingertips_m(self, q_hand_rad: np.ndarray) -> np.ndarray:
        self.data.qpos[self.qpos_adr] = q_hand_rad
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.tip_ids].copy()
