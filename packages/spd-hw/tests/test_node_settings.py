"""Typed node settings: checked when the graph is built (bad key, bad value), carried across the process
boundary as JSON and pickle; the sim and the robot graph come from the one definition."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from spd_hw._errors import ConfigError, SpdHwError
from spd_hw._launcher import GraphConfig, ProcessSpec
from spd_hw._messages import PedalState
from spd_hw._node_kinds import KINDS
from spd_hw._node_settings import ArmSettings, CameraSettings, HeartbeatSettings, parse_settings
from spd_hw._teleop import (
    RobotTeleopConfig,
    SimTeleopConfig,
    build_graph,
    build_robot_graph,
    build_sim_graph,
    robot_station,
    sim_station,
)

REQUIRED = {"arm": {"side": "left"}, "hand": {"side": "left"}, "camera": {"camera": "top"}}
REQUIRED.update(recorder={"root": "/tmp/eps", "sources": {}}, leader={"operator": "operator"})


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_a_bad_key_is_an_error_naming_it_and_the_valid_keys(kind):
    with pytest.raises(ConfigError, match=r"unknown key 'rate_hzz'; valid keys: ") as e:
        GraphConfig("/tmp", [ProcessSpec("p", kind, {**REQUIRED.get(kind, {}), "rate_hzz": 1.0})])
    assert isinstance(e.value, SpdHwError) and "process 'p'" in str(e.value)
    for f in dataclasses.fields(KINDS[kind][1]):
        assert f.name in str(e.value)


@pytest.mark.parametrize(
    "kind, params, says",
    [
        ("arm", {"side": "middle"}, r"'side' = 'middle': expected one of \('left', 'right'\)"),
        ("arm", {"side": "left", "backend": "vcan"}, r"'backend' = 'vcan': expected one of \('emulated', 'can'\)"),
        ("arm", {"side": "left", "leader": 3}, r"'leader' = 3: expected a list of str"),
        ("arm", {"side": "left", "watchdog": {"timeout": 1}}, r"'watchdog': unknown key 'timeout'; valid keys: command_timeout_s"),
        ("arm", {"side": "left", "follower": {"kp_nm_per_rad": ["x"]}}, r"'kp_nm_per_rad'\[0\] = 'x': expected float"),
        ("arm", {"side": "left", "sim_control": "ctl"}, r"'sim_control' needs backend 'emulated'"),
        ("heartbeat", {"rate_hz": "fast"}, r"'rate_hz' = 'fast': expected float"),
        ("heartbeat", {"exit_after_ticks": True}, r"'exit_after_ticks' = True: expected int"),
        ("leader", {"mode": "auto"}, r"give an 'operator' or a 'webxr' publisher"),
        ("leader", {"operator": "op", "mode": "replay"}, r"expected one of \('auto', 'retarget', 'stream_targets'\)"),
        ("camera", {"camera": "top", "fps": 121}, r"'fps' must be within \(0, 120\]"),
        ("camera", {"camera": "top", "pose_from": {"left_leg": "x"}}, r"'pose_from' key 'left_leg'"),
        ("recorder", {"root": "/tmp"}, r"missing key\(s\) \['sources'\]"),
    ],
)  # fmt: skip
def test_a_bad_value_is_an_error_naming_the_key_and_what_it_should_be(kind, params, says):
    with pytest.raises(ConfigError, match=says):
        ProcessSpec("p", kind, params)


def test_camera_fps_bounds_are_inclusive_of_120_and_exclusive_of_0():
    assert CameraSettings("top", fps=120).fps == 120.0
    for bad in (0, -1, 120.001):
        with pytest.raises(ConfigError, match="fps"):
            CameraSettings("top", fps=bad)


@given(
    st.text(min_size=1, max_size=12).filter(lambda k: k not in {"rate_hz", "exit_after_ticks", "exit_code"})
)
def test_any_unknown_key_is_named_in_the_error(key):
    with pytest.raises(ConfigError) as e:
        parse_settings(HeartbeatSettings, {key: 1})
    assert repr(key) in str(e.value) and "valid keys: rate_hz, exit_after_ticks, exit_code" in str(e.value)


def test_settings_cross_the_process_boundary_as_json_and_pickle(tmp_path):
    graph = build_sim_graph(SimTeleopConfig(operator_stream="op.h5"), tmp_path / "eps", str(tmp_path))
    back = GraphConfig.from_json(graph.to_json())
    assert [(p.name, p.params) for p in back.processes] == [(p.name, p.params) for p in graph.processes]
    assert pickle.loads(pickle.dumps(graph)).processes == graph.processes
    arm = back.process("left_arm").params
    assert (
        isinstance(arm, ArmSettings) and arm.leader == ("leader",) and arm.watchdog.command_timeout_s == 0.5
    )
    # A dict and the dataclass are the same settings.
    assert ProcessSpec("a", "arm", dataclasses.asdict(arm)).params == arm


def test_sim_and_robot_graphs_come_from_one_definition_with_different_backends(tmp_path):
    sim = build_sim_graph(SimTeleopConfig(), tmp_path / "eps", str(tmp_path))
    robot = build_robot_graph(RobotTeleopConfig(), tmp_path / "eps", str(tmp_path))
    assert sim == build_graph(sim_station(SimTeleopConfig()), tmp_path / "eps", str(tmp_path))
    assert robot == build_graph(robot_station(RobotTeleopConfig()), tmp_path / "eps", str(tmp_path))
    shared = ["leader", "left_arm", "left_hand", "right_arm", "right_hand", "cam_top", "cam_left_wrist"]
    shared += ["cam_right_wrist", "recorder"]
    for name in shared:
        s, r = sim.process(name), robot.process(name)
        assert (s.kind, s.on_exit, s.stop_order, s.nice) == (r.kind, r.on_exit, r.stop_order, r.nice), name
    assert sim.process("recorder").params.sources == robot.process("recorder").params.sources
    backends = {n: (sim.process(n).params.backend, robot.process(n).params.backend) for n in shared[1:-1]}
    assert backends == {
        "left_arm": ("emulated", "can"), "right_arm": ("emulated", "can"),
        "left_hand": ("sim", "sharpa_sdk"), "right_hand": ("sim", "sharpa_sdk"),
        "cam_top": ("sim", "realsense"), "cam_left_wrist": ("sim", "realsense"), "cam_right_wrist": ("sim", "realsense"),
    }  # fmt: skip
    # Operator inputs differ by station: a replay in sim; WebXR, glove and a pedal on the robot.
    assert {p.name for p in sim.processes} - set(shared) == {"operator"}
    assert {p.name for p in robot.processes} - set(shared) == {"pedal", "webxr", "glove"}
    # The pedal, where there is one, is the arms' reset and the recorder's record button.
    assert robot.process("left_arm").params.pedal == "pedal" and sim.process("left_arm").params.pedal is None
    assert robot.process("recorder").params.auto_start is False and sim.process("recorder").params.auto_start


def test_pedal_buttons_are_read_by_name():
    state = PedalState(buttons=np.array([0, 1, 0], np.uint8))
    assert [state.pressed(b) for b in PedalState.BUTTONS] == [False, True, False]
    with pytest.raises(ConfigError, match="valid pedal buttons: clutch, record, reset"):
        state.pressed("brake")
