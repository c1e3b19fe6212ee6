"""Export the kinematic Sharpa Wave hand (`hand_model.kinematic_hand_model`) as a URDF string.

Only for the dex-retargeting comparison in `spd bench retarget`: dex-retargeting (pinocchio) reads URDF,
Menagerie ships MJCF. The URDF has one link per MuJoCo body, a revolute joint per hinge (same name, axis,
range) or a fixed joint, and a fixed child link per fingertip site (`{side}_{finger}_fingertip`). No
geometry or inertia: kinematics only. `tests/test_urdf_export.py` checks the chain by re-parsing it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from spd_retarget._errors import SpdRetargetError
from spd_retarget._hand_model import fingertip_site_names, kinematic_hand_model
from spd_retarget._quaternion import mat_from_wxyz


def rpy_from_mat(R: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a (3, 3) rotation matrix."""
    pitch = np.arcsin(-np.clip(R[2, 0], -1.0, 1.0))
    if abs(np.cos(pitch)) > 1e-9:
        roll = np.arctan2(R[2, 1], R[2, 2])
        yaw = np.arctan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = np.arctan2(-R[0, 1], R[1, 1])
    return np.array([roll, pitch, yaw])


def _origin(pos: np.ndarray, quat_wxyz: np.ndarray) -> str:
    xyz = " ".join(f"{v:.9g}" for v in pos)
    rpy = " ".join(f"{v:.9g}" for v in rpy_from_mat(mat_from_wxyz(quat_wxyz)))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def hand_urdf(side: str) -> str:
    """URDF text of one hand's kinematic chain with fingertip links."""
    m = kinematic_hand_model(side)
    lines = [f'<robot name="{side}_sharpa_wave">']
    for b in range(1, m.nbody):
        lines.append(f'  <link name="{m.body(b).name}"/>')
    for b in range(1, m.nbody):
        parent = m.body_parentid[b]
        if parent == 0:
            if np.any(m.body_pos[b]) or not np.allclose(m.body_quat[b], [1, 0, 0, 0]):
                raise SpdRetargetError("the hand root must sit at the world origin")
            continue  # the root link
        jnt_adr, jnt_num = m.body_jntadr[b], m.body_jntnum[b]
        origin = _origin(m.body_pos[b], m.body_quat[b])
        if jnt_num == 0:
            lines.append(
                f'  <joint name="{m.body(b).name}_fixed" type="fixed"><parent link="{m.body(parent).name}"/>'
                f'<child link="{m.body(b).name}"/>{origin}</joint>'
            )
            continue
        if jnt_num != 1 or m.jnt_type[jnt_adr] != mujoco.mjtJoint.mjJNT_HINGE or np.any(m.jnt_pos[jnt_adr]):
            raise SpdRetargetError(f"body {m.body(b).name}: only one hinge at the body origin is supported")
        axis = " ".join(f"{v:.9g}" for v in m.jnt_axis[jnt_adr])
        lo, hi = m.jnt_range[jnt_adr]
        lines.append(
            f'  <joint name="{m.joint(jnt_adr).name}" type="revolute"><parent link="{m.body(parent).name}"/>'
            f'<child link="{m.body(b).name}"/>{origin}<axis xyz="{axis}"/>'
            f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="1" velocity="10"/></joint>'
        )
    for name in fingertip_site_names(side):
        s = m.site(name)
        lines.append(f'  <link name="{name}"/>')
        lines.append(
            f'  <joint name="{name}_fixed" type="fixed"><parent link="{m.body(s.bodyid[0]).name}"/>'
            f'<child link="{name}"/>{_origin(s.pos, s.quat)}</joint>'
        )
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
