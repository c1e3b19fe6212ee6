"""A pluggable command source: the process that publishes the arms' and hands' `command` instead of the leader.

The graph's default command source is the teleop leader (`spd_hw._leader`). Any other process that publishes
`JointCommand` on topic `command` (56-D joint targets [rad] in `spd_sim.joints` order, nominally 60 Hz) can
take its place: a trained policy (spd-apps' `spd_apps.policy_node`), a scripted trajectory, a replay. spd-hw
only needs its entry function as an importable `"module:function"` with the process-kind signature
`run(name, params, graph) -> int` (see `spd_hw._node_kinds`); it imports nothing of the command source's package
until the process starts, so spd-hw stays free of policy (torch) dependencies.

The command source gets, in `params["inputs"]`, the publisher name of every observation topic of the graph:

    {"left_arm": "left_arm", "right_arm": "right_arm", "left_hand": "left_hand", "right_hand": "right_hand",
     "cam_top": "cam_top", "cam_left_wrist": "cam_left_wrist", "cam_right_wrist": "cam_right_wrist"}

(topic -> publisher; subscribe with `Node.subscribe(publisher, [topic])`). Safety is not its job: the arm
followers clip targets into the joint limits and the reference speed, and their watchdogs take the arms to
the damped, then torque-off state when its commands stop (process dead, stalled, or publishing nothing),
exactly as for a dead leader (`spd_hw._watchdog`, bounds in the README).
"""

from __future__ import annotations

import dataclasses
import importlib

from spd_hw._errors import ConfigError
from spd_hw._launcher import ExitPolicy, ProcessSpec
from spd_sim import joints


@dataclasses.dataclass
class CommandSource:
    """A process that publishes `command` in place of the leader (no leader or operator input then runs)."""

    entry: str
    """The process entry function as `"module:function"` (for example `"spd_apps.policy_node:run_policy_node"`)
    or a kind of `spd_hw._node_kinds.KINDS`."""
    params: dict = dataclasses.field(default_factory=dict)
    """Its own configuration (JSON-serializable); `inputs` is added (the observation publishers, above)."""
    name: str = "command_source"
    """Process name, also its publisher name (the arms, hands and recorder subscribe to it)."""
    on_exit: ExitPolicy = "restart"
    """As the leader's: restarted after a crash (the arms are safe meanwhile, and their faults latch)."""
    max_restarts: int = 3

    def __post_init__(self) -> None:
        from spd_hw._node_kinds import KINDS

        if self.entry not in KINDS:
            module, sep, func = self.entry.partition(":")
            if not sep or not module or not func:
                raise ConfigError(
                    f"command source {self.entry!r}: give 'module:function' or one of {sorted(KINDS)}"
                )


def observation_publishers(cameras: tuple[str, ...]) -> dict[str, str]:
    """topic -> publisher of every observation stream of the graph (arm and hand states, camera JPEGs)."""
    out = {f"{s}_{k}": f"{s}_{k}" for s in joints.SIDES for k in ("arm", "hand")}
    out.update({f"cam_{c}": f"cam_{c}" for c in cameras})
    return out


def command_source_spec(source: CommandSource, cameras: tuple[str, ...]) -> ProcessSpec:
    """The graph's process for `source`: started last and stopped first (like the leader)."""
    params = {**source.params, "inputs": observation_publishers(cameras)}
    return ProcessSpec(
        source.name,
        source.entry,
        params,
        on_exit=source.on_exit,
        max_restarts=source.max_restarts,
        stop_order=0,
    )


def resolve_entry(entry: str):
    """The function named by `"module:function"`; a clear `ConfigError` when it does not import."""
    module_name, _, func = entry.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        raise ConfigError(f"command source {entry!r}: module {module_name!r} does not import ({e})") from e
    fn = getattr(module, func, None)
    if fn is None:
        raise ConfigError(f"command source {entry!r}: module {module_name!r} has no function {func!r}")
    return fn
