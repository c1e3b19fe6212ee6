import numpy as np
import pytest

import spd_sim
from spd_hw._operator_replay import read_operator_stream, synthetic_operator_stream, write_operator_stream
from spd_sim import joints


def test_synthetic_stream_stays_inside_the_joint_limits_and_moves():
    s = synthetic_operator_stream(4.0)
    assert len(s) == 240 and np.all(np.diff(s.t_ns) > 0)
    lim = joints.JOINT_LIMITS_RAD
    assert np.all(s.q_target_rad >= lim[:, 0]) and np.all(s.q_target_rad <= lim[:, 1])
    assert np.ptp(s.q_target_rad[:, joints.LEFT_ARM], axis=0).min() > 0.1


def test_operator_streams_round_trip_through_hdf5(tmp_path):
    s = synthetic_operator_stream(1.0)
    write_operator_stream(tmp_path / "operator.h5", s)
    back = read_operator_stream(tmp_path / "operator.h5")
    np.testing.assert_array_equal(back.q_target_rad, s.q_target_rad)
    np.testing.assert_array_equal(back.clutch, s.clutch)


def test_a_broken_operator_stream_is_rejected(tmp_path):
    from spd_hw._errors import SpdHwError

    (tmp_path / "x.h5").write_bytes(b"not hdf5")
    with pytest.raises(SpdHwError, match="cannot read"):
        read_operator_stream(tmp_path / "x.h5")


def test_the_leaders_retarget_tick_returns_56_targets_that_follow_the_wrist():
    from spd_hw._leader import retarget_tick
    from spd_retarget import Retargeter

    retargeter = Retargeter()
    s = synthetic_operator_stream(2.0)
    qs = [
        retarget_tick(retargeter, s.wrist_pos_m[i], s.wrist_xyzw[i], s.keypoints_m[i], True)
        for i in range(0, 120, 4)
    ]
    qs = np.array(qs)
    assert qs.shape == (30, 56) and np.all(np.isfinite(qs))
    lim = joints.JOINT_LIMITS_RAD
    assert np.all(qs >= lim[:, 0] - 1e-9) and np.all(qs <= lim[:, 1] + 1e-9)
    # The wrists move in circles with the clutch held: the arm joints move too.
    assert np.ptp(qs[:, joints.LEFT_ARM], axis=0).max() > 0.01
    np.testing.assert_allclose(qs[0, joints.LEFT_HAND], spd_sim.home_qpos()[joints.LEFT_HAND], atol=1e-6)


def test_the_leader_process_drives_an_arm_through_spd_retarget(tmp_path):
    import json
    import time
    from pathlib import Path

    from spd_hw._launcher import GraphConfig, Launcher, ProcessSpec
    from spd_hw._messages import Safety
    from spd_hw._node import Node

    run_dir = str(tmp_path)
    graph = GraphConfig(
        run_dir,
        [
            ProcessSpec("operator", "operator_replay", {}, stop_order=0),
            ProcessSpec("leader", "leader", {"operator": "operator", "mode": "retarget"}, stop_order=0),
            ProcessSpec(
                "left_arm",
                "arm",
                {"side": "left", "backend": "emulated", "leader": "leader"},
                on_exit="stop_graph",
            ),
        ],
    )
    launcher = Launcher(graph)
    launcher.start()
    probe = Node("probe", run_dir)
    cmd_sub = probe.subscribe("leader", ["command"], mode="all")
    arm_sub = probe.subscribe("left_arm", ["left_arm"], mode="all")
    cmds, safety = [], []
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 4.0:
            cmds += [m["q_rad"].copy() for m in cmd_sub.poll(20)]
            safety += [int(m["safety"]) for m in arm_sub.poll(0)]
            launcher.poll()
    finally:
        launcher.stop("test over")
        probe.close()
    stats = json.loads(Path(run_dir, "leader.stats.json").read_text())
    assert stats["retargeted"] > 60 and stats["direct"] == 0
    cmds = np.array(cmds)
    assert np.ptp(cmds[:, joints.LEFT_ARM], axis=0).max() > 0.05  # the wrist circles move the arm
    assert safety.count(Safety.ACTIVE) > 100 and Safety.DAMPED not in safety


def test_the_leader_retargets_webxr_wrists_with_the_pedal_clutch(tmp_path):
    import json
    import time
    from pathlib import Path

    from spd_hw._launcher import GraphConfig, Launcher, ProcessSpec
    from spd_hw._messages import JointCommand, PedalState, WristPoses
    from spd_hw._node import Node

    run_dir = str(tmp_path)
    inputs = Node("inputs", run_dir)  # stands in for the webxr and pedal processes
    inputs.bind()
    graph = GraphConfig(
        run_dir, [ProcessSpec("leader", "leader", {"webxr": "inputs", "pedal": "inputs", "mode": "retarget"})]
    )
    launcher = Launcher(graph)
    launcher.start()
    sub = Node("probe", run_dir).subscribe("leader", [JointCommand.TOPIC], mode="all")
    cmds = []
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 4.0:
            t = time.monotonic() - t0
            p = np.array([[-0.2, 1.1 + 0.1 * np.sin(3 * t), -0.3], [0.2, 1.1, -0.3]])
            xyzw = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
            inputs.publish_msg(WristPoses(p, xyzw, np.array([True, True])))
            inputs.publish_msg(PedalState(np.array([0, 1, 0], np.uint8)))  # clutch held
            cmds += [m["q_rad"].copy() for m in sub.poll(0)]
            time.sleep(1 / 60)
    finally:
        launcher.stop("test over")
        inputs.close()
    stats = json.loads(Path(run_dir, "leader.stats.json").read_text())
    assert stats["retargeted"] > 30
    cmds = np.array(cmds)
    assert np.ptp(cmds[:, joints.LEFT_ARM], axis=0).max() > 0.02  # the left wrist moved up and down
