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
    sites: dict[str, str] | None = None,
) -> np.ndarray:
    """56-D joint vector whose wrist sites reach `targets_m[side]` (world frame, metres) as well as possible.

    Only arm joints move; hand joints keep `q_init_rad` (default: home). Joint limits hold. `sites[side]`
    names another site of that side's hand to place instead of the wrist (e.g. a fingertip of
    `FINGERTIP_SITES`; its position depends on the hand joints of `q_init_rad`).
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
            name = (sites or {}).get(side, WRIST_SITES[side])
            site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
            err = np.asarray(target) - data.site_xpos[site]
            mujoco.mj_jacSite(model, data, jac, None, site)
            arm = joints.arm_slice(side)
            j = jac[:, dadr[arm]]
            dq = j.T @ np.linalg.solve(j @ j.T + damping * np.eye(3), err)
            q[arm] += np.clip(dq, -0.2, 0.2)
        q = joints.clip_to_limits(q)
    return q


def reach_trajectory(
    model: mujoco.MjModel,
    waypoints_m: list[dict[str, np.ndarray]],
    ticks_per_segment: int | list[int],
    q_start_rad: np.ndarray | None = None,
    sites: dict[str, str] | None = None,
) -> np.ndarray:
    """(n_ticks, 56) commands moving from `q_start_rad` (default home) through IK solutions of each waypoint,
    linearly in joints; `ticks_per_segment` is one count for all segments or one per waypoint; `sites` as in
    `wrist_ik`."""
    q_prev = home_qpos() if q_start_rad is None else np.asarray(q_start_rad, dtype=np.float64)
    counts = (
        [ticks_per_segment] * len(waypoints_m) if isinstance(ticks_per_segment, int) else ticks_per_segment
    )
    out = []
    for wp, n in zip(waypoints_m, counts, strict=True):
        q_next = wrist_ik(model, wp, q_prev, sites=sites)
        for a in np.linspace(0.0, 1.0, n, endpoint=False):
            out.append((1 - a) * q_prev + a * q_next)
        q_prev = q_next
    out.append(q_prev)
    return np.asarray(out)


FINGER_CURL_RAD = {"MCP_FE": 1.3, "PIP": 1.5, "DIP": 1.2, "CMC_FE": 1.0, "IP": 1.2}
"""Flexion of a curled digit, per joint kind (within every Sharpa Wave limit)."""


def hand_shape_q(q_rad: np.ndarray, side: str, curled: tuple[str, ...]) -> np.ndarray:
    """`q_rad` (56,) with the digits in `curled` (names of `joints.FINGERS`) of `side`'s hand flexed.

    ("thumb", "middle", "ring", "pinky") gives a pointing hand; all five a fist."""
    q = np.asarray(q_rad, dtype=np.float64).copy()
    for i, name in enumerate(joints.JOINT_NAMES):
        prefix = f"{side}_"
        if not name.startswith(prefix):
            continue
        digit, _, kind = name[len(prefix) :].partition("_")
        if digit in curled and kind in FINGER_CURL_RAD:
            q[i] = FINGER_CURL_RAD[kind]
    return joints.clip_to_limits(q)
