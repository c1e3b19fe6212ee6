"""A command source for `test_command_source.py`, imported by the graph's subprocess as a "module:function".

It plays the part a policy plays in spd-apps: it subscribes to both arms' and hands' states (from
`params["inputs"]`), waits for them, and publishes `command` at 60 Hz: the measured start pose with a sine of
`amplitude_rad` on J1 of each arm.
"""

from __future__ import annotations

import math
import time

import numpy as np

from spd_hw._messages import ArmState, HandState, JointCommand
from spd_hw._node import Node
from spd_sim import joints


def run_sine_node(name: str, params: dict, graph) -> int:
    node = Node(name, graph.run_dir)
    node.install_signal_handlers()
    node.bind()
    inputs = params["inputs"]
    subs = []
    for side in joints.SIDES:
        subs.append(
            (node.subscribe(inputs[f"{side}_arm"], [ArmState.topic(side)]), ArmState, joints.arm_slice(side))
        )
        subs.append(
            (
                node.subscribe(inputs[f"{side}_hand"], [HandState.topic(side)]),
                HandState,
                joints.hand_slice(side),
            )
        )
    q0 = np.zeros(joints.NUM_JOINTS)
    state = {"t0": None, "commands": 0}
    amplitude = float(params.get("amplitude_rad", 0.3))

    def tick() -> None:
        if state["t0"] is None:
            got = []
            for sub, cls, sl in subs:
                sub.poll()
                topic = next(iter(sub.topics))
                m = sub.get(topic, cls)
                if m is None:
                    return
                got.append((sl, m[0].q_rad))
            for sl, q in got:
                q0[sl] = q
            state["t0"] = time.monotonic()
        t = time.monotonic() - state["t0"]
        q = q0.copy()
        for side in joints.SIDES:
            q[joints.arm_slice(side).start] += amplitude * math.sin(2 * math.pi * 0.5 * t)
        node.publish_msg(JointCommand(q_rad=joints.clip_to_limits(q)))
        state["commands"] += 1

    node.stats_hook = lambda: {"commands": state["commands"]}
    node.spin(60.0, tick)
    node.close()
    return 0
