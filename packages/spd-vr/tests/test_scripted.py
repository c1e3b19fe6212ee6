"""The scripted operator drives the sim through the Retargeter and records episodes like spd-vr does."""

from __future__ import annotations

import numpy as np

from spd_vr._scripted import scripted_tasks
from spd_vr._scripted.operator import Operator, hand_shape, interp_rot, rot_axis


def test_the_jenga_push_succeeds_by_the_rubric_and_records_a_complete_episode(jenga_episode):
    from spd_data import read_sim_episode, validate_episode

    result, path = jenga_episode
    assert result.success and result.score >= 1, result
    ep = read_sim_episode(path)
    assert ep.complete and ep.n_ticks == result.n_ticks
    assert ep.task_sample["task"] == "jenga_tower_extract" and ep.task_sample["seed"] == 0
    assert np.all(np.diff(ep.t_ns) > 0)
    assert ep.contact[:, :].any(), "the pushing hand must touch the tower"
    assert not ep.contact[0].any()
    # Commands come from the retargeter: inside the joint limits, and the arms move.
    from spd_sim.joints import JOINT_LIMITS_RAD

    assert np.all(ep.command >= JOINT_LIMITS_RAD[:, 0] - 1e-9) and np.all(
        ep.command <= JOINT_LIMITS_RAD[:, 1] + 1e-9
    )
    assert np.ptp(ep.command[:, :6], axis=0).max() + np.ptp(ep.command[:, 28:34], axis=0).max() > 0.2
    validate_episode(path)


def test_recorded_states_replay_through_the_commands(jenga_episode):
    """Stepping the rebuilt scene from a recorded state with the recorded command reaches the next state."""
    import json

    from spd_data import read_sim_episode
    from spd_sim import tasks

    _, path = jenga_episode
    ep = read_sim_episode(path)
    scene = tasks.reconstruct(json.dumps(ep.task_sample))
    k = ep.n_ticks // 2
    scene.set_state(ep.state[k])
    scene.step(ep.command[k])
    np.testing.assert_allclose(scene.qpos_robot, ep.robot_q_rad()[k + 1], atol=1e-4)


def test_hand_shapes_blend_from_flat_to_fist_per_digit():
    from spd_retarget import pose_keypoints_palm

    np.testing.assert_allclose(hand_shape("right"), pose_keypoints_palm("flat", "right"))
    np.testing.assert_allclose(hand_shape("left", rest=1.0), pose_keypoints_palm("fist", "left"))
    point = hand_shape("right", rest=1.0, index=0.0)
    np.testing.assert_allclose(point[5:10], pose_keypoints_palm("flat", "right")[5:10])
    np.testing.assert_allclose(point[10:], pose_keypoints_palm("fist", "right")[10:])


def test_rotation_interpolation_ends_at_both_poses():
    R0 = rot_axis([0, 0, 1], 0.3)
    R1 = rot_axis([1, 1, 0], 1.2) @ R0
    np.testing.assert_allclose(interp_rot(R0, R1, 0.0), R0, atol=1e-12)
    np.testing.assert_allclose(interp_rot(R0, R1, 1.0), R1, atol=1e-9)


def test_operator_inputs_reproduce_the_world_target_through_the_clutch():
    """An engaged clutch anchored at home maps the operator's WebXR wrist pose onto the world target."""
    from spd_retarget import ClutchConfig, WristClutch, mat_from_wxyz, xyzw_to_wxyz
    from spd_sim import tasks

    scene, _ = tasks.reset_task("jenga_tower_extract", seed=1)
    op = Operator(scene, np.random.default_rng(0))
    home_p, home_R = op.wrist_pose("right")
    from spd_retarget import wxyz_from_mat

    clutch = WristClutch(home_p, wxyz_from_mat(home_R), ClutchConfig())
    first = op.hand_inputs()["right"]
    clutch.update(True, first.wrist_position_m, xyzw_to_wxyz(first.wrist_quat_xyzw))
    goal_p = home_p + np.array([0.05, 0.02, -0.04])
    goal_R = rot_axis([0, 0, 1], 0.2) @ home_R
    op.target["right"].p_world_m, op.target["right"].R_world = goal_p, goal_R
    inp = op.hand_inputs()["right"]
    p, wxyz = clutch.update(True, inp.wrist_position_m, xyzw_to_wxyz(inp.wrist_quat_xyzw))
    np.testing.assert_allclose(p, goal_p, atol=1e-9)
    np.testing.assert_allclose(mat_from_wxyz(wxyz), goal_R, atol=1e-9)


def test_every_scripted_task_is_a_registered_task():
    from spd_sim import tasks

    assert "jenga_tower_extract" in scripted_tasks()
    for t in scripted_tasks():
        tasks.get(t)


def test_an_unscripted_task_raises_spd_vrs_error_naming_the_scripted_tasks():
    import pytest

    from spd_vr import SpdVrError, UnknownScriptedTask
    from spd_vr._scripted import script_for

    with pytest.raises(
        UnknownScriptedTask, match="scripted tasks: bottles_stand_on_mark, bottles_toss_in_bin"
    ) as e:
        script_for("jenga_tower")  # a registered task without a script
    assert isinstance(e.value, SpdVrError) and isinstance(e.value, LookupError)
    assert e.value.valid == scripted_tasks()
