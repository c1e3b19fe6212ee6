"""`spd deploy --real`: a policy in closed loop on the real-robot stack, spd-hw's process graph.

The graph is spd-hw's teleop graph with the policy node (`spd_apps.policy_node`) as its command source in
the leader's place: arms (DM driver, follower with its reference-speed limit, watchdog), hands, cameras and
recorder are unchanged, so the fail-safe is spd-hw's (a dead or stalled policy process trips the arms'
stale-command watchdog like a dead leader). `sim=True` runs the hardware-in-the-loop graph (emulated DM
motors on a virtual CAN bus, sim hands, rendered cameras); otherwise the station's hardware graph
(`robot`: a `spd_hw._teleop.RobotTeleopConfig`, by default socketcan can0/can1, Sharpa hands, RealSense
cameras; `spd deploy --real` fills it from its station flags).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile

from spd_apps.policy_node import ENTRY, PolicyNodeConfig
from spd_hw import RobotTeleopConfig

POLICY_PROCESS = "policy"
"""The policy node's process (and publisher) name in the graph."""


@dataclasses.dataclass
class RealDeployConfig:
    policy: PolicyNodeConfig
    sim: bool = True
    """The hardware-in-the-loop sim graph (True) or the robot's hardware graph (False)."""
    camera_fps: float | None = None
    """Sim camera rate (None: spd-hw's default, 30 fps); a software-rendering box may need less."""
    record: bool = True
    task: str = "policy_deploy"
    run_dir: str | None = None
    robot: RobotTeleopConfig = dataclasses.field(default_factory=RobotTeleopConfig)
    """The station's hardware (`sim=False`): CAN channels per arm, hand and camera backends and their args,
    the pedal; its `metadata` and `command_source` are set here (the policy node)."""


def command_source(policy: PolicyNodeConfig):
    from spd_hw import CommandSource

    params = {k: v for k, v in dataclasses.asdict(policy).items() if k != "inputs"}
    return CommandSource(entry=ENTRY, params=params, name=POLICY_PROCESS)


def start_real_deploy(config: RealDeployConfig, out_dir: str | os.PathLike):
    """Build and start the graph; returns spd-hw's running `Launcher` (`run()` supervises, `stop()` ends)."""
    from spd_hw import SimTeleopConfig, start_sim_teleop

    metadata = {"operator": "policy", "task": config.task}
    if config.sim:
        kw = {} if config.camera_fps is None else {"camera_fps": config.camera_fps}
        sim = SimTeleopConfig(
            record=config.record,
            metadata=metadata,
            command_source=command_source(config.policy),
            run_dir=config.run_dir,
            **kw,
        )
        return start_sim_teleop(sim, out_dir)
    from spd_hw import Launcher, preflight_episode_root

    preflight_episode_root(out_dir)
    run_dir = config.run_dir or tempfile.mkdtemp(prefix="spd-hw-")
    launcher = Launcher(robot_graph(config, out_dir, run_dir))  # the pedal records
    launcher.start()
    return launcher


def robot_graph(config: RealDeployConfig, out_dir: str | os.PathLike, run_dir: str):
    """The station's process graph (`spd_hw._launcher.GraphConfig`) with the policy node as command source."""
    from spd_hw import build_robot_graph

    robot = dataclasses.replace(
        config.robot,
        metadata={**config.robot.metadata, "operator": "policy", "task": config.task},
        command_source=command_source(config.policy),
    )
    return build_robot_graph(robot, out_dir, run_dir)
