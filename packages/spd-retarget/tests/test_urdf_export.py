import xml.etree.ElementTree as ET

import numpy as np

from spd_retarget._hand_model import fingertip_site_names, kinematic_hand_model
from spd_retarget._quaternion import mat_from_wxyz, random_wxyz
from spd_retarget._urdf_export import hand_urdf, rpy_from_mat


def _rpy_to_mat(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def test_rpy_round_trips_rotation_matrices():
    rng = np.random.default_rng(0)
    for _ in range(20):
        R = mat_from_wxyz(random_wxyz(rng))
        assert np.allclose(_rpy_to_mat(*rpy_from_mat(R)), R, atol=1e-9)


def test_urdf_forward_kinematics_matches_mujoco_fingertips():
    """Walk the URDF chain at a random configuration and compare fingertip positions with MuJoCo."""
    import mujoco

    side = "right"
    root = ET.fromstring(hand_urdf(side))
    joints_by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
    m = kinematic_hand_model(side)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    d.qpos[:] = rng.uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
    mujoco.mj_kinematics(m, d)
    q_by_name = {m.joint(j).name: d.qpos[m.jnt_qposadr[j]] for j in range(m.njnt)}

    def world_T(link):
        if link not in joints_by_child:
            return np.eye(4)
        j = joints_by_child[link]
        o = j.find("origin")
        T = np.eye(4)
        T[:3, :3] = _rpy_to_mat(*map(float, o.get("rpy").split()))
        T[:3, 3] = list(map(float, o.get("xyz").split()))
        if j.get("type") == "revolute":
            axis = np.array(list(map(float, j.find("axis").get("xyz").split())))
            th = q_by_name[j.get("name")]
            K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
            Rj = np.eye(4)
            Rj[:3, :3] = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
            T = T @ Rj
        return world_T(j.find("parent").get("link")) @ T

    for name in fingertip_site_names(side):
        assert np.allclose(world_T(name)[:3, 3], d.site(name).xpos, atol=1e-7)
