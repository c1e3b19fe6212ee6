import mujoco
import numpy as np
import pytest

from spd_retarget import UnknownChoiceError
from spd_retarget._wrist_ik import WristIK, WristIKConfig, arm_submodel, pose_error
from spd_sim import WRIST_SITES, joint_qpos_adr, joints, robot_model


def test_arm_submodel_forward_kinematics_matches_the_full_robot():
    full = robot_model()
    d = mujoco.MjData(full)
    adr = joint_qpos_adr(full)
    rng = np.random.default_rng(0)
    for side in joints.SIDES:
        sub = arm_submodel(side)
        ds = mujoco.MjData(sub)
        for _ in range(5):
            q = rng.uniform(*joints.JOINT_LIMITS_RAD.T)
            d.qpos[adr] = q
            mujoco.mj_kinematics(full, d)
            ds.qpos[:] = q[joints.arm_slice(side)]
            mujoco.mj_kinematics(sub, ds)
            site = WRIST_SITES[side]
            assert np.allclose(d.site(site).xpos, ds.site(site).xpos, atol=1e-12)
            assert np.allclose(d.site(site).xmat, ds.site(site).xmat, atol=1e-12)


def _random_reachable_targets(rng, n, width_rad=1.2):
    """FK of random joint configurations: uniform within +-width_rad of home per joint, inside the limits.

    Differential IK is local: from home it converges for every such target; for configurations drawn over
    the whole joint range it may settle on another branch or stall at a joint limit (not a teleop case:
    the clutch feeds it continuous targets).
    """
    fk = WristIK()
    home = WristIK()
    out = []
    for _ in range(n):
        q = {}
        for side in joints.SIDES:
            lo, hi = joints.JOINT_LIMITS_RAD[joints.arm_slice(side)].T
            q[side] = np.clip(
                home.q_arm_rad(side) + rng.uniform(-width_rad, width_rad, 6), lo + 0.05, hi - 0.05
            )
        fk.reset(q)
        out.append({s: fk.wrist_pose(s) for s in joints.SIDES})
    return out


@pytest.mark.parametrize("model", ["per_arm", "full"])
def test_wrist_ik_reaches_random_reachable_targets_within_1mm_and_1deg_within_limits_and_speed(model):
    rng = np.random.default_rng(42)
    for targets in _random_reachable_targets(rng, 8 if model == "per_arm" else 3):
        ik = WristIK(WristIKConfig(model=model))  # from home each time
        max_step = ik.max_step_rad
        prev = {s: ik.q_arm_rad(s) for s in joints.SIDES}
        for _ in range(400):  # 6.7 s at 60 Hz
            q = ik.step(targets)
            for s in joints.SIDES:
                lo, hi = joints.JOINT_LIMITS_RAD[joints.arm_slice(s)].T
                assert np.all(q[s] >= lo) and np.all(q[s] <= hi)
                assert np.all(np.abs(q[s] - prev[s]) <= max_step + 1e-9)
                prev[s] = q[s]
        for s in joints.SIDES:
            e_p, e_r = pose_error(*ik.wrist_pose(s), *targets[s])
            assert e_p < 1e-3 and np.rad2deg(e_r) < 1.0, (s, e_p, np.rad2deg(e_r))


def test_unreachable_targets_never_break_joint_or_velocity_limits():
    ik = WristIK()
    far = {
        s: (np.array([2.0, (1 if s == "left" else -1) * 2.0, -1.0]), np.array([0.0, 1.0, 0.0, 0.0]))
        for s in joints.SIDES
    }
    prev = {s: ik.q_arm_rad(s) for s in joints.SIDES}
    for _ in range(200):
        q = ik.step(far)
        for s in joints.SIDES:
            lo, hi = joints.JOINT_LIMITS_RAD[joints.arm_slice(s)].T
            assert np.all(q[s] >= lo) and np.all(q[s] <= hi)
            assert np.all(np.abs(q[s] - prev[s]) <= ik.max_step_rad + 1e-9)
            prev[s] = q[s]


def test_per_arm_and_full_model_give_the_same_commands():
    a, b = WristIK(WristIKConfig(model="per_arm")), WristIK(WristIKConfig(model="full"))
    targets = _random_reachable_targets(np.random.default_rng(5), 1)[0]
    for _ in range(30):
        qa, qb = a.step(targets), b.step(targets)
    for s in joints.SIDES:
        assert np.allclose(qa[s], qb[s], atol=1e-6)


def test_unknown_model_lists_valid_choices():
    with pytest.raises(UnknownChoiceError, match="per_arm"):
        WristIK(WristIKConfig(model="both"))
