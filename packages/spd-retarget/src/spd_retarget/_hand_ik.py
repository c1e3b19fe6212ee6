"""Hand IK: five fingertip targets in the robot palm frame -> 22 Sharpa Wave joint angles.

Two solvers, same interface (`HandIK.solve`), chosen by `HandIKConfig.method`:

    * `"mink"` (default): differential IK on the kinematic hand (`FingertipPositionsTask` on the five
      fingertip sites, a light posture task, joint and velocity limits as a box; `spd_retarget._diff_ik`),
      `iterations` QP iterations per tick (2), warm-started from the last solution.
    * `"mocap"`: the issue's mocap IK: five mocap bodies tied to the fingertip sites by `connect`
      equalities in a fixed-base, contact-free simulation of the hand (`hand_model.mocap_hand_model`);
      each tick moves the mocaps and calls `mj_step` `mocap_steps` times. MuJoCo joint limits are soft, so
      the result is clipped into the limits.

`spd bench retarget` measures both on the same target stream; the default is the one that is faster at
equal accuracy (see README: mink, because at equal fingertip error mocap needs more mj_steps than mink
needs QP iterations). The output always lies within `spd_sim.joints` limits.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import mink
import mujoco
import numpy as np

from spd_retarget._diff_ik import BoxLimits, DiffIK
from spd_retarget._errors import InvalidInputError, check_choice
from spd_retarget._fingertip_task import FingertipPositionsTask
from spd_retarget._hand_model import (
    TIP_TARGET_BODIES,
    MocapHandConfig,
    fingertip_site_names,
    hand_limits_rad,
    hand_qpos_adr,
    kinematic_hand_model,
    mocap_hand_model,
)
from spd_sim import joints
from spd_sim.rates import CONTROL_DT_S

HandIKMethod = Literal["mink", "mocap"]
HAND_IK_METHODS: tuple[str, ...] = ("mink", "mocap")


@dataclasses.dataclass(frozen=True)
class HandIKConfig:
    method: HandIKMethod = "mink"
    dt_s: float = CONTROL_DT_S
    # mink
    iterations: int = 2
    """QP iterations per tick. 2 tracks a smooth reachable stream to p99 < 0.3 mm (4: < 0.15 mm at 2x the
    cost); see the README table. The wrists keep the issue's 4."""
    qp_path: str = "lean"
    solver: str = "daqp"
    fingertip_cost: float = 1.0
    """Per metre of fingertip error."""
    posture_cost: float = 1e-3
    """Pulls redundant dofs (thumb, PIP/DIP split, pinky CMC) towards `posture_q_rad`; see README for the sweep."""
    lm_damping: float = 1e-2
    """Damps steps towards unreachable targets (fist-through-palm, over-spread)."""
    max_velocity_rad_s: float = 12.0
    """Finger joint speed limit; ~0.2 rad per tick, the Sharpa Wave's fingers close in ~0.15 s."""
    posture_q_rad: tuple[float, ...] | None = None
    """None: the middle of each joint's range, which keeps the redundant thumb off its limits."""
    # mocap
    mocap_steps: int = 8
    mocap: MocapHandConfig = MocapHandConfig()


class HandIK:
    """Fingertip IK of one hand. State: the last solution (22,) [rad], the next tick's warm start."""

    def __init__(self, side: str, config: HandIKConfig = HandIKConfig()):
        check_choice("side", side, joints.SIDES)
        check_choice("hand IK method", config.method, HAND_IK_METHODS)
        if config.iterations < 1 or config.mocap_steps < 1:
            raise InvalidInputError("HandIKConfig.iterations and mocap_steps must be >= 1")
        self.side = side
        self.config = config
        self.limits_rad = hand_limits_rad(side)
        if config.method == "mink":
            self.model = kinematic_hand_model(side)
            self.configuration = mink.Configuration(self.model)
            self.data = self.configuration.data
            self.tips = FingertipPositionsTask(
                self.model,
                fingertip_site_names(side),
                cost=config.fingertip_cost,
                lm_damping=config.lm_damping,
            )
            posture = np.zeros(self.model.nq)
            self.qpos_adr = hand_qpos_adr(self.model, side)
            mid = self.limits_rad.mean(axis=1)
            posture[self.qpos_adr] = (
                mid if config.posture_q_rad is None else np.clip(config.posture_q_rad, *self.limits_rad.T)
            )
            box = BoxLimits(
                q_lower_rad=self.model.jnt_range[:, 0].copy(),
                q_upper_rad=self.model.jnt_range[:, 1].copy(),
                v_max_rad_s=np.full(self.model.nv, config.max_velocity_rad_s),
            )
            self.ik = DiffIK(
                self.configuration,
                [self.tips],
                box,
                config.qp_path,
                config.solver,
                posture_cost=config.posture_cost,
                posture_q_rad=posture,
            )
        else:
            self.model = mocap_hand_model(side, config.mocap)
            self.data = mujoco.MjData(self.model)
            self.qpos_adr = hand_qpos_adr(self.model, side)
            self.mocap_ids = np.array(
                [self.model.body_mocapid[self.model.body(b).id] for b in TIP_TARGET_BODIES]
            )
        self.tip_site_ids = np.array([self.model.site(n).id for n in fingertip_site_names(side)])
        self.reset(np.zeros(joints.NUM_HAND_JOINTS))

    def reset(self, q_hand_rad: np.ndarray) -> None:
        """Set the hand joints (22,) [rad] (clipped into limits) and zero the mocap hand's velocities."""
        q = np.asarray(q_hand_rad, dtype=np.float64)
        if q.shape != (joints.NUM_HAND_JOINTS,) or not np.all(np.isfinite(q)):
            raise InvalidInputError(f"q_hand_rad must be finite with shape (22,), got {q.shape}")
        self.data.qpos[self.qpos_adr] = np.clip(q, *self.limits_rad.T)
        self.data.qvel[:] = 0.0
        mujoco.mj_kinematics(self.model, self.data)
        if self.config.method == "mink":
            self.configuration.update()
        else:
            self.data.mocap_pos[self.mocap_ids] = self.data.site_xpos[self.tip_site_ids]

    @property
    def q_hand_rad(self) -> np.ndarray:
        return np.clip(self.data.qpos[self.qpos_adr], *self.limits_rad.T)

    def fingertips_m(self) -> np.ndarray:
        """Fingertip positions (5, 3) [m] of the current solution, in the palm frame."""
        return self.data.site_xpos[self.tip_site_ids].copy()

    def solve(self, p_palm_tips_m: np.ndarray) -> np.ndarray:
        """One tick: fingertip targets (5, 3) [m] in the robot palm frame (thumb..pinky) -> joints (22,) [rad]."""
        targets = np.asarray(p_palm_tips_m, dtype=np.float64)
        if targets.shape != (5, 3) or not np.isfinite(np.sum(targets)):
            raise InvalidInputError(
                f"fingertip targets must be finite with shape (5, 3), got {targets.shape}"
            )
        if self.config.method == "mink":
            self.tips.set_target(targets)
            self.ik.iterate(self.config.iterations, self.config.dt_s)
        else:
            self.data.mocap_pos[self.mocap_ids] = targets
            for _ in range(self.config.mocap_steps):
                mujoco.mj_step(self.model, self.data)
            lo, hi = self.limits_rad.T
            q = self.data.qpos[self.qpos_adr]
            outside = (q < lo) | (q > hi)
            if np.any(outside):  # soft limits overshot: project back, stop those joints
                self.data.qpos[self.qpos_adr] = np.clip(q, lo, hi)
                self.data.qvel[self.qpos_adr[outside]] = 0.0
            mujoco.mj_kinematics(self.model, self.data)
        return self.q_hand_rad
