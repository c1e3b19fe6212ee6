"""A pluggable command source in the leader's place: graph wiring, and a stalled or dead source makes the
arms safe within the watchdog's bound, exactly as a dead leader does.

The graph run (sim arms and hands, no cameras, recorder) uses `sine_command_source.run_sine_node`, imported
by the subprocess as "sine_command_source:run_sine_node" (this folder is put on PYTHONPATH).
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from spd_hw._command_source import CommandSource, resolve_entry
from spd_hw._errors import ConfigError
from spd_hw._messages import Safety
from spd_hw._teleop import (
    SIM_WATCHDOG,
    RobotTeleopConfig,
    SimTeleopConfig,
    build_robot_graph,
    build_sim_graph,
    read_node_stats,
    start_sim_teleop,
)
from spd_hw._watchdog import WatchdogConfig
from spd_sim import joints

MARGIN_S = 0.5
ENTRY = "sine_command_source:run_sine_node"


def test_a_command_source_entry_must_be_module_colon_function_or_a_kind():
    with pytest.raises(ConfigError, match="module:function"):
        CommandSource(entry="not_a_kind")
    assert CommandSource(entry="leader").entry == "leader"
    with pytest.raises(ConfigError, match="does not import"):
        resolve_entry("no_such_module_here:run")
    with pytest.raises(ConfigError, match="no function 'nope'"):
        resolve_entry("spd_hw._leader:nope")


@pytest.mark.parametrize(
    "config, build",
    [(SimTeleopConfig, build_sim_graph), (RobotTeleopConfig, build_robot_graph)],
    ids=["sim", "robot"],
)
def test_the_command_source_replaces_the_operator_inputs_and_leader_and_sees_every_observation(
    config, build, tmp_path
):
    source = CommandSource(ENTRY, {"amplitude_rad": 0.2}, name="policy")
    graph = build(config(command_source=source), tmp_path / "eps", str(tmp_path))
    names = {p.name for p in graph.processes}
    assert not names & {"operator", "webxr", "glove", "leader"}
    assert ("pedal" in names) == (config is RobotTeleopConfig)  # the pedal still records and resets
    src = graph.process("policy")
    assert src.kind == ENTRY and src.stop_order == 0 and src.params["amplitude_rad"] == 0.2
    assert set(src.params["inputs"]) == {
        "left_arm", "right_arm", "left_hand", "right_hand", "cam_top", "cam_left_wrist", "cam_right_wrist"
    }  # fmt: skip
    for side in joints.SIDES:
        assert graph.process(f"{side}_arm").params.leader == ("policy",)
        assert graph.process(f"{side}_hand").params.leader == ("policy",)
    assert graph.process("recorder").params.sources["command"] == "policy"
    # The default is still the leader.
    default = build(config(), tmp_path / "eps", str(tmp_path))
    assert default.process("left_arm").params.leader == ("leader",)
    assert "leader" in {p.name for p in default.processes}


@pytest.fixture(scope="module")
def stalled_run(tmp_path_factory):
    here = str(Path(__file__).parent)
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = here + (os.pathsep + old if old else "")
    out = tmp_path_factory.mktemp("episodes")
    cfg = SimTeleopConfig(
        cameras=(),
        command_source=CommandSource(ENTRY, {"amplitude_rad": 0.3}, name="policy"),
        run_dir=str(tmp_path_factory.mktemp("run")),
    )
    try:
        launcher = start_sim_teleop(cfg, out)
    finally:
        if old is None:
            del os.environ["PYTHONPATH"]
        else:
            os.environ["PYTHONPATH"] = old
    marks = {}
    try:
        t_end = time.monotonic() + 30
        while read_node_stats(launcher.run_dir).get("policy", {}).get("commands", 0) < 150:
            assert time.monotonic() < t_end, "the command source published nothing"
            launcher.poll()
            time.sleep(0.05)
        marks["stall"] = time.monotonic_ns()
        launcher.send_signal("policy", signal.SIGSTOP)  # stalled: alive, publishing nothing
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            launcher.poll()
            time.sleep(0.02)
        launcher.send_signal("policy", signal.SIGCONT)
        time.sleep(0.3)
    finally:
        launcher.stop("test over")
    (ep,) = sorted(p for p in out.iterdir() if p.is_dir())
    return {"launcher": launcher, "marks": marks, "episode": ep}


def _stream(ep, name):
    with h5py.File(ep / f"{name}.h5", "r") as f:
        return {k: f[k][:] for k in f}


def test_the_arms_tracked_the_command_source(stalled_run):
    ep = stalled_run["episode"]
    cmd = _stream(ep, "command")
    assert len(cmd["t_ns"]) > 100
    arm = _stream(ep, "left_arm")
    active = arm["safety"] == Safety.ACTIVE
    assert active.sum() > 100
    idx = np.clip(np.searchsorted(cmd["t_ns"], arm["command_t_ns"][active]), 0, len(cmd["t_ns"]) - 1)
    err = arm["q_rad"][active] - cmd["command"][idx][:, joints.LEFT_ARM]
    assert np.sqrt(np.mean(err[len(err) // 3 :] ** 2)) < 0.08
    assert np.ptp(cmd["command"][:, joints.LEFT_ARM.start]) > 0.2


def test_a_stalled_command_source_makes_the_arms_safe_within_the_bound(stalled_run, safe_transition):
    wd = WatchdogConfig(**SIM_WATCHDOG)
    for side in joints.SIDES:
        arm = _stream(stalled_run["episode"], f"{side}_arm")
        i_damped, i_off = safe_transition(arm, "stale_command")
        last_cmd = arm["command_t_ns"][i_damped]
        assert 0 < last_cmd <= stalled_run["marks"]["stall"] + 1e8
        t_damped, t_off = arm["t_ns"][i_damped], arm["t_ns"][i_off]
        assert (t_damped - last_cmd) / 1e9 <= wd.command_timeout_s + 1 / 120 + MARGIN_S
        assert (t_off - t_damped) / 1e9 <= wd.damped_hold_s + 1 / 120 + MARGIN_S
        # Latched: the source resumed publishing after SIGCONT, the arm stayed off.
        assert np.all(arm["safety"][i_off:] == Safety.OFF)
