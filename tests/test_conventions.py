"""spd-policy cannot import spd-sim (it must install without MuJoCo), so it restates the few conventions it
needs; these tests keep the copies equal to the definitions in spd-sim."""

import spd_policy as batch  # the batch conventions are re-exported by the package
import spd_sim
from spd_sim import joints, rates


def test_policy_joint_width_is_the_robot_joint_vector():
    assert batch.JOINT_DIM == joints.NUM_JOINTS


def test_policy_camera_order_is_spd_sims():
    assert tuple(batch.CAMERA_NAMES) == tuple(spd_sim.CAMERA_NAMES)


def test_policy_image_size_and_rate_match_the_renderer_and_training_grid():
    assert (spd_sim.D405.height_px, spd_sim.D405.width_px) == batch.IMAGE_HW
    assert batch.CONTROL_RATE_HZ == rates.TRAIN_HZ


def test_policy_image_cadence_is_the_training_grids():
    assert batch.IMAGE_EVERY_STEPS == rates.IMAGE_EVERY_STEPS


def test_spd_datas_renderer_and_loader_use_spd_sims_camera_size():
    import spd_data

    config = spd_data.RenderConfig()
    assert (config.height_px, config.width_px) == (spd_sim.D405.height_px, spd_sim.D405.width_px)
    assert tuple(config.cameras) == tuple(spd_sim.CAMERA_NAMES)
