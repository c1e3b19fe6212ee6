"""`spd deploy --real --sim`: a policy checkpoint in closed loop on spd-hw's hardware-in-the-loop graph.

Two runs of the graph (emulated DM motors on a virtual CAN bus, sim hands, sim cameras at 5 fps to fit two
cores, the recorder): the CLI with a local checkpoint for a few seconds, and `start_real_deploy` with the policy
node stepping a policy server, SIGKILLed mid-run. The policy is an untrained small policy saved as a checkpoint
(its commands move the arms).
"""

from __future__ import annotations

import re
import signal
import time

import h5py
import numpy as np
import pytest

from spd_apps.policy_node import PolicyNodeConfig
from spd_apps.real_deploy import POLICY_PROCESS, RealDeployConfig, start_real_deploy
from spd_hw import JointSpeedClamp
from spd_sim import joints

ARM_SPEED_RAD_S = 1.0
HAND_SPEED_RAD_S = 4.0
MARGIN_S = 1.0
"""Extra time over spd-hw's documented watchdog bound: messaging and scheduling of a ~10-process graph on a
loaded 2-core box (spd-hw's own graph test, test_teleop.py, allows the same)."""


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A run folder with an untrained small policy checkpoint carrying identity normalisation statistics."""
    import torch

    from spd_policy import Normalization, Policy, PolicyConfig, save_checkpoint

    run = tmp_path_factory.mktemp("policy_run")
    torch.manual_seed(0)
    model = Policy(PolicyConfig.small())
    config = {"train": {"model": model.cfg.to_dict()}}
    norm = Normalization.identity(joints.NUM_JOINTS)
    save_checkpoint(run, 0, model, dict(model.state_dict()), [], config, norm_stats=norm)
    return run


def _episode(root):
    (ep,) = sorted(p for p in root.iterdir() if p.is_dir())
    return ep


def _stream(ep, name):
    with h5py.File(ep / f"{name}.h5", "r") as f:
        return {k: f[k][:] for k in f}


@pytest.fixture(scope="module")
def cli_run(checkpoint, tmp_path_factory):
    from spd_apps import cli

    out = tmp_path_factory.mktemp("deploy_episodes")
    argv = ["deploy", "--real", "--sim", "--checkpoint", str(checkpoint), "--duration", "20", "--quiet"]
    # 20 s: in the full suite on a contended 2-core box the policy process made 1 step in 8 s (alone: passes in 4 s)
    argv += ["--camera-fps", "5", "--out", str(out)]
    argv += ["--arm-speed", str(ARM_SPEED_RAD_S), "--hand-speed", str(HAND_SPEED_RAD_S)]
    return cli.main(argv), _episode(out)


def test_deploy_real_sim_runs_and_records_the_policys_commands(cli_run):
    rc, ep = cli_run
    assert rc == 0
    cmd = _stream(ep, "command")
    # Enough commands for the checks below; how many a 4 s run publishes depends on the machine's load (a 60 Hz
    # loop on an idle box gives ~200; 29 were seen at load 20 on 2 cores), so no rate is asserted.
    assert len(cmd["t_ns"]) > 16
    # Timestamps strictly increase and no command comes early (the 60 Hz loop never runs fast); how far a
    # loaded box falls behind is a speed figure, not asserted here.
    interval_ms = np.diff(cmd["t_ns"]) / 1e6
    assert interval_ms.min() > 0 and np.median(interval_ms) > 15.0, interval_ms
    assert np.ptp(cmd["command"][:, joints.LEFT_ARM], axis=0).max() > 0.2  # the policy moved the arm


def test_the_speed_clamp_held_on_every_published_command(cli_run):
    cmd = _stream(cli_run[1], "command")["command"]
    step = np.abs(np.diff(cmd, axis=0))
    limit = JointSpeedClamp(ARM_SPEED_RAD_S, HAND_SPEED_RAD_S).limits_rad_s() / 60.0
    assert np.all(step <= limit * (1 + 1e-6) + 1e-9), (step / limit).max()
    lo, hi = joints.JOINT_LIMITS_RAD[:, 0], joints.JOINT_LIMITS_RAD[:, 1]
    assert np.all((cmd[1:] >= lo - 1e-9) & (cmd[1:] <= hi + 1e-9))  # the first one is half-way from q


def test_the_arms_tracked_the_policys_commands(cli_run):
    from spd_hw import Safety

    ep = cli_run[1]
    cmd = _stream(ep, "command")
    for side in joints.SIDES:
        arm = _stream(ep, f"{side}_arm")
        active = arm["safety"] == Safety.ACTIVE
        assert active.sum() > 20, side  # enough for the RMS below; how soon the policy starts depends on load
        idx = np.clip(np.searchsorted(cmd["t_ns"], arm["command_t_ns"][active]), 0, len(cmd["t_ns"]) - 1)
        err = arm["q_rad"][active] - cmd["command"][idx][:, joints.arm_slice(side)]
        rms = np.sqrt(np.mean(err[len(err) // 3 :] ** 2))
        assert rms < 0.08, (side, rms)


def test_killing_a_server_backed_policy_process_makes_the_arms_safe_within_the_bound(
    checkpoint, tmp_path_factory
):
    """`spd deploy --real --sim --server ws://...`: the policy node steps a `spd serve` server instead of a local
    checkpoint; SIGKILLing that node mid-run makes both arms damp, then switch off, within the watchdog's bound.

    One graph run for both (the CLI run above covers the local-checkpoint policy node): each run of the ~10-process
    graph costs about a minute of the suite on two cores."""
    import threading

    from spd_hw import FAULT_CODES, SIM_WATCHDOG, Safety, WatchdogConfig, read_node_stats
    from spd_policy import PolicyRuntime, PolicyServer

    srv = PolicyServer(PolicyRuntime.load(checkpoint).new_session, "127.0.0.1", 0, token=None)
    thread = threading.Thread(target=srv.serve_forever, daemon=True)
    thread.start()
    assert srv.ready.wait(30)
    out = tmp_path_factory.mktemp("server_kill_episodes")
    policy = PolicyNodeConfig(server=f"ws://127.0.0.1:{srv.port}", arm_speed_rad_s=ARM_SPEED_RAD_S)
    try:
        launcher = start_real_deploy(RealDeployConfig(policy, sim=True, camera_fps=5.0), out)
        try:
            t_end = time.monotonic() + 60
            while True:
                stats = read_node_stats(launcher.run_dir).get(POLICY_PROCESS, {})
                if stats.get("image_steps", 0) >= 2 and stats.get("commands", 0) >= 60:
                    break
                assert time.monotonic() < t_end, (
                    f"the policy node stepped too little through the server: {stats}"
                )
                launcher.poll()
                time.sleep(0.05)
            kill_ns = time.monotonic_ns()
            launcher.send_signal(POLICY_PROCESS, signal.SIGKILL)
            t_end = time.monotonic() + 2.5
            while time.monotonic() < t_end:
                launcher.poll()
                time.sleep(0.02)
        finally:
            launcher.stop("test over")
    finally:
        srv.stop()
        thread.join(10)
    ep = _episode(out)
    cmd = _stream(ep, "command")["command"]
    assert len(cmd) > 16
    step = np.abs(np.diff(cmd, axis=0))
    assert np.all(step <= JointSpeedClamp(ARM_SPEED_RAD_S, 6.0).limits_rad_s() / 60.0 * (1 + 1e-6) + 1e-9)
    wd = WatchdogConfig(**SIM_WATCHDOG)
    for side in joints.SIDES:
        arm = _stream(ep, f"{side}_arm")
        damped = np.flatnonzero(arm["safety"] == Safety.DAMPED)
        off = np.flatnonzero(arm["safety"] == Safety.OFF)
        assert len(damped) and len(off), side
        assert arm["fault"][damped[0]] == FAULT_CODES["stale_command"], side
        last_cmd = arm["command_t_ns"][damped[0]]
        assert 0 < last_cmd <= kill_ns + 1e8
        t_damped, t_off = arm["t_ns"][damped[0]], arm["t_ns"][off[0]]
        assert (t_damped - last_cmd) / 1e9 <= wd.command_timeout_s + 1 / 120 + MARGIN_S
        assert (t_off - t_damped) / 1e9 <= wd.damped_hold_s + 1 / 120 + MARGIN_S
    exits = [w for _, n, w in launcher.events if n == POLICY_PROCESS and w.startswith("exited")]
    assert exits == ["exited rc=-9"]


def _deploy_args(*flags: str):
    """`spd deploy --real --checkpoint runs/ckpt FLAGS` parsed by the command's own parser."""
    from spd_apps.cli import command_parser

    return command_parser("deploy").parse_args(["--real", "--checkpoint", "runs/ckpt", *flags])


def test_station_flags_fill_the_robot_graph_without_hardware(tmp_path):
    """`spd deploy --real` without --sim: the flags reach the arm, hand, camera and pedal processes."""
    from spd_apps.cmd_deploy import real_deploy_config
    from spd_apps.real_deploy import robot_graph

    args = _deploy_args(
        "--left-can", "can2", "--right-can", "can3", "--can-interface", "pcan",
        "--left-hand-ip", "10.0.0.11", "--right-hand-ip", "10.0.0.12",
        "--camera", "top=123456789012", "--camera", "left_wrist=218622270001",
        "--pedal-hid", "05f3:00ff", "--task", "jenga_tower_extract",
    )  # fmt: skip
    config = real_deploy_config(args)
    assert config.sim is False
    graph = robot_graph(config, tmp_path / "episodes", str(tmp_path / "run"))
    params = {p.name: p.params if isinstance(p.params, dict) else vars(p.params) for p in graph.processes}
    assert (params["left_arm"]["can_channel"], params["right_arm"]["can_channel"]) == ("can2", "can3")
    assert params["left_arm"]["can_interface"] == "pcan" and params["left_arm"]["leader"] == (POLICY_PROCESS,)
    assert params["left_hand"]["backend_args"] == {"ip": "10.0.0.11"}
    assert params["right_hand"]["backend_args"] == {"ip": "10.0.0.12"}
    assert params["cam_top"]["backend"] == "realsense"
    assert params["cam_top"]["backend_args"] == {"serial": "123456789012"}
    assert params["cam_left_wrist"]["backend_args"] == {"serial": "218622270001"}
    assert params["cam_right_wrist"]["backend_args"] == {}  # any connected RealSense
    assert params["pedal"]["backend_args"] == {"vendor_id": 0x05F3, "product_id": 0x00FF}
    assert params[POLICY_PROCESS]["checkpoint"] == "runs/ckpt"
    assert params["recorder"]["metadata"]["task"] == "jenga_tower_extract"
    assert "leader" not in params and "webxr" not in params


def test_station_defaults_and_opencv_devices():
    from spd_apps.cmd_deploy import real_deploy_config
    from spd_hw import RobotTeleopConfig

    robot = real_deploy_config(_deploy_args("--pedal-backend", "keyboard")).robot
    base = RobotTeleopConfig()
    assert robot.can_channels == base.can_channels and robot.hand_args == base.hand_args
    assert robot.pedal_backend == "keyboard" and robot.pedal_args == {}
    robot = real_deploy_config(
        _deploy_args("--camera-backend", "opencv", "--camera", "top=4", "--camera", "left_wrist=/dev/video6",
                     "--pedal-hid", "1:2")
    ).robot  # fmt: skip
    assert robot.camera_args["top"] == {"device": 4} and robot.camera_args["left_wrist"] == {
        "device": "/dev/video6"
    }


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (("--sim", "--left-can", "can2"), "--left-can: station hardware flags are for --real without --sim"),
        ((), "--pedal-hid VID:PID"),
        (("--pedal-hid", "05f3"), "expects VID:PID"),
        (("--pedal-hid", "1:2", "--camera", "front=1"), "cameras: top, left_wrist, right_wrist"),
        (("--pedal-hid", "1:2", "--camera", "top=1", "--camera", "top=2"), "given twice"),
        (("--pedal-hid", "1:2", "--camera-fps", "5"), "--camera-fps"),
    ],
)
def test_bad_station_flags_are_refused_with_the_valid_choices(flags, message):
    from spd_apps.cmd_deploy import real_deploy_config

    with pytest.raises(ValueError, match=re.escape(message)):
        real_deploy_config(_deploy_args(*flags))


def test_sim_deploy_still_builds_the_hardware_in_the_loop_config():
    from spd_apps.cmd_deploy import real_deploy_config

    config = real_deploy_config(_deploy_args("--sim", "--camera-fps", "5"))
    assert config.sim is True and config.camera_fps == 5.0
