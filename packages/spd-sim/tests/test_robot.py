import subprocess
import sys

import mujoco
import numpy as np
import pytest

from spd_sim import _physics as physics
from spd_sim import _robot as robot
from spd_sim import joints, rates


@pytest.fixture(scope="module")
def model():
    return robot.robot_model()


def test_model_has_56_position_actuators_and_no_gripper(model):
    assert model.nu == 56 and model.nq == 56
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "left_link_left_finger") == -1
    assert model.neq == 0 and model.nkey == 0


def test_physics_options_are_the_collection_settings(model):
    assert model.opt.timestep == pytest.approx(1 / 480)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.noslip_iterations == 1
    assert rates.SUBSTEPS_PER_CONTROL == 8


def test_yam_pro_gives_j3_and_j4_the_40_to_1_motor(model):
    for side in joints.SIDES:
        for j in ("joint3", "joint4"):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{side}_{j}")
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_{j}")
            assert model.dof_armature[model.jnt_dofadr[jid]] == pytest.approx(robot.DM4340.armature_kgm2)
            np.testing.assert_allclose(model.actuator_forcerange[aid], [-28.0, 28.0])
        j5 = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_joint5")
        np.testing.assert_allclose(model.actuator_forcerange[j5], [-10.0, 10.0])


def test_stock_yam_keeps_the_10_to_1_j4():
    stock = robot.robot_model(robot.RobotConfig(yam_pro=False))
    aid = mujoco.mj_name2id(stock, mujoco.mjtObj.mjOBJ_ACTUATOR, "left_joint4")
    np.testing.assert_allclose(stock.actuator_forcerange[aid], [-10.0, 10.0])


def test_cameras_exist_with_d405_field_of_view(model):
    for name in robot.CAMERA_NAMES:
        cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name)
        assert cid >= 0, name
        assert model.cam_fovy[cid] == pytest.approx(robot.D405.fovy_deg)


def test_wrist_cameras_ride_on_the_ulnar_side_of_their_hand(model):
    data = mujoco.MjData(model)
    data.qpos[robot.joint_qpos_adr(model)] = robot.home_qpos()
    mujoco.mj_forward(model, data)
    for side in joints.SIDES:
        cam = data.cam(f"{side}_wrist").xpos
        pinky = data.site(f"{side}_pinky_fingertip").xpos
        thumb = data.site(f"{side}_thumb_fingertip").xpos
        assert np.linalg.norm(cam - pinky) < np.linalg.norm(cam - thumb)


def test_home_pose_holds_still_under_gravity(model):
    data = mujoco.MjData(model)
    adr = robot.joint_qpos_adr(model)
    data.qpos[adr] = robot.home_qpos()
    data.ctrl[:] = robot.home_qpos()
    mujoco.mj_step(model, data, nstep=480)
    assert np.abs(data.qpos[adr] - robot.home_qpos()).max() < 1e-3


def test_position_targets_are_tracked(model):
    data = mujoco.MjData(model)
    adr = robot.joint_qpos_adr(model)
    target = robot.home_qpos()
    target[joints.LEFT_ARM] += [0.2, 0.1, -0.1, 0.1, 0.2, 0.3]
    # Curl every finger to 30% of its flexion range (abduction joints stay at 0, so fingers don't collide).
    flex = np.array([0.0 if "AA" in n else 0.3 for n in joints.HAND_JOINTS])
    target[joints.LEFT_HAND] = flex * joints.JOINT_LIMITS_RAD[joints.LEFT_HAND, 1]
    data.qpos[adr] = robot.home_qpos()
    data.ctrl[:] = target
    mujoco.mj_step(model, data, nstep=2 * 480)
    assert np.abs(data.qpos[adr] - target).max() < 0.05


def test_translucent_arms_change_colours_but_not_physics():
    opaque = robot.robot_model()
    clear = robot.robot_model(robot.RobotConfig(translucent_arms=0.3))
    np.testing.assert_array_equal(opaque.body_mass, clear.body_mass)
    np.testing.assert_array_equal(opaque.geom_size, clear.geom_size)
    robot_geoms = [g for g in range(clear.ngeom) if clear.body(clear.geom_bodyid[g]).name.startswith("left_")]
    assert np.allclose(clear.geom_rgba[robot_geoms, 3], 0.3)


def test_missing_menagerie_root_names_the_model_and_location(tmp_path):
    code = "import spd_sim; spd_sim.robot_model()"
    env = {"MENAGERIE_ROOT": str(tmp_path), "PATH": "/usr/bin:/bin"}
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert r.returncode != 0
    assert "i2rt_yam" in r.stderr and str(tmp_path) in r.stderr


def test_physics_options_apply_sleep_flag():
    spec = robot.robot_spec()
    physics.apply_physics_options(spec, physics.PhysicsOptions(sleep=True))
    assert spec.compile().opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP)
