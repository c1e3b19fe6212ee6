"""Scripted robot motion for benchmarks and tests: joint trajectories that bring the hands to given points.

A small damped-least-squares IK on the arm joints (wrist position only). This is not the teleop IK (that is
spd-retarget's mink solver); it exists so spd-sim can exercise contacts without depending on spd-retarget.
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_sim import joints
from spd_sim._robot import WRIST_SITES, home_qpos, joint_dof_adr, joint_qpos_adr


def wrist_ik(
    model: mujoco.MjModel,
    targets_m: dict[str, np.ndarray],
    q_init_rad: np.ndarray | None = None,
    iterations: int = 60,
    damping: float = 1e-2,
) -> np.ndarray:
    """56-D joint vector whose wrist sites reach `targets_m[side]` (world frame, metres) as well as possible.

    Only arm joints move; hand joints keep `q_init_rad` (default: home). Joint limits hold.
    """
    data = mujoco.MjData(model)
    qadr, dadr = joint_qpos_adr(model), joint_dof_adr(model)
    q = (home_qpos() if q_init_rad is None else np.asarray(q_init_rad, dtype=np.float64)).copy()
    jac = np.zeros((3, model.nv))
    for _ in range(iterations):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        for side, target in targets_m.items():
            site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, WRIST_SITES[side])
            err = np.asarray(target) - data.site_xpos[site]
            mujoco.mj_jacSite(model, data, jac, None, site)
            arm = joints.arm_slice(side)
            j = jac[:, dadr[arm]]
            dq = j.T @ np.linalg.solve(j @ j.T + damping * np.eye(3), err)
            q[arm] += np.clip(dq, -0.2, 0.2)
        q = joints.clip_to_limits(q)
    return q


def reach_trajectory(
    model: mujoco.MjModel, waypoints_m: list[dict[str, np.ndarray]], ticks_per_segment: int
) -> np.ndarray:
    """(n_ticks, 56) commands moving from home through IK solutions of each waypoint, linearly in joints."""
    q_prev = home_qpos()
    out = []
    for wp in waypoints_m:
        q_next = wrist_ik(model, wp, q_prev)
        for a in np.linspace(0.0, 1.0, ticks_per_segment, endpoint=False):
            out.append((1 - a) * q_prev + a * q_next)
        q_prev = q_next
    out.append(q_prev)
    return np.asarray(out)
