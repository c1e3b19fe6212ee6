import numpy as np

import spd_sim
from spd_data._mirror import mirror_replay_error, mirror_robot_qpos, mirrored_body_pairs


def test_every_robot_body_has_a_mirror_partner(robot):
    pairs = mirrored_body_pairs(robot)
    robot_bodies = [b for b in range(robot.nbody) if robot.body(b).name.startswith(("left_", "right_"))]
    assert sorted(b for b, _ in pairs) == robot_bodies


def test_mirror_robot_qpos_twice_is_the_identity(robot):
    q = np.random.default_rng(0).uniform(-1, 1, robot.nq)
    np.testing.assert_array_equal(mirror_robot_qpos(robot, mirror_robot_qpos(robot, q)), q)


def test_a_mirrored_trajectory_replays_as_the_mirrored_motion(robot, scripted):
    home = spd_sim.home_qpos()
    commands = np.array([scripted(i, home) for i in range(180)])  # 3 s at 60 Hz, both arms moving
    err = mirror_replay_error(robot, home, commands)
    # The YAM chain is not exactly mirror-symmetric: at rest the reflected bodies sit 0.05 mm apart (measured
    # 5.0e-5 m); after 3 s of motion they stay within 0.06 mm (measured 5.4e-5 m) and the joints within
    # 0.25 mrad (measured 2.4e-4 rad). The bounds leave 4x margin over those figures.
    assert err.max_static_error_m < 1e-4
    assert err.max_body_error_m < 2e-4
    assert err.max_joint_error_rad < 1e-3
    # the check is sharp: swapping the sides without the sign flips of the yaw/roll joints is far off
    swap_only = mirror_replay_error(
        robot, home, commands, mirror_fn=lambda q: q[..., spd_sim.joints.MIRROR_PERM]
    )
    assert swap_only.max_body_error_m > 0.01
