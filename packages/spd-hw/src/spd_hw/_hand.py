"""The Sharpa Wave hand driver: a backend seam (vendor SDK or sim) and the hand process (120 Hz).

Backends (`HAND_BACKENDS`):
    sim         the hand of `spd_hw._arm_model.arm_model(side)` in MuJoCo: Menagerie's position actuators
                track the targets; the arm is held at home; stepped 4 x 480 Hz per 120 Hz tick.
    sharpa_sdk  the vendor SDK (position control over Ethernet), imported only when chosen. Its Python
                module name is `SHARPA_SDK_MODULE`; without it, `BackendUnavailable` says what to install.

The hand process subscribes to the leader's `command`, sends the hand's 22 targets (clipped into
`spd_sim.joints.JOINT_LIMITS_RAD`) and publishes `{side}_hand` (`HandState`) every tick. A stale command
(older than `command_timeout_s`) holds the last target: the hand is position-controlled with the vendor's
current limits, so holding is its safe state.
"""

from __future__ import annotations

import importlib
import logging
import time
from typing import Protocol

import mujoco
import numpy as np

from spd_hw._arm_model import arm_model, home_arm_q_rad
from spd_hw._errors import BackendUnavailable, lookup
from spd_hw._launcher import GraphConfig
from spd_hw._messages import HandState, JointCommand
from spd_hw._node import Node
from spd_hw._node_settings import HandSettings
from spd_sim import joints
from spd_sim.rates import SIM_HZ

_log = logging.getLogger(__name__)

SHARPA_SDK_MODULE = "sharpa_wave_sdk"


class HandBackend(Protocol):
    def set_targets(self, q_rad: np.ndarray) -> None:
        """(22,) joint position targets [rad]."""

    def read_q(self) -> np.ndarray:
        """(22,) measured joint positions [rad]."""

    def close(self) -> None: ...


class SimHandBackend:
    """A simulated Sharpa Wave hand on spd-sim's model; `advance(dt_s)` steps its physics."""

    def __init__(self, side: str):
        self.arm = arm_model(side)
        self.model = self.arm.model
        self.data = mujoco.MjData(self.model)
        self._arm_q = home_arm_q_rad(side)
        self.data.qpos[self.arm.arm_qpos_adr] = self._arm_q
        self.data.ctrl[self.arm.hand_actuator_ids] = self.data.qpos[self.arm.hand_qpos_adr]
        self.side = side

    def set_targets(self, q_rad: np.ndarray) -> None:
        self.data.ctrl[self.arm.hand_actuator_ids] = q_rad

    def advance(self, dt_s: float) -> None:
        for _ in range(max(1, round(dt_s * SIM_HZ))):
            self.data.qpos[self.arm.arm_qpos_adr] = self._arm_q  # the arm is someone else's: hold it
            self.data.qvel[self.arm.arm_dof_adr] = 0.0
            mujoco.mj_step(self.model, self.data)

    def read_q(self) -> np.ndarray:
        return self.data.qpos[self.arm.hand_qpos_adr].copy()

    def close(self) -> None:
        pass


class SharpaSdkBackend:
    """The vendor SDK backend. Adapter over the SDK's hand object: `connect(ip)`, `set_joint_positions(q)`,
    `get_joint_positions()`, `disconnect()` (adapt these four calls to the SDK release in use)."""

    def __init__(self, side: str, ip: str = "192.168.1.10"):
        try:
            sdk = importlib.import_module(SHARPA_SDK_MODULE)
        except ImportError as e:
            raise BackendUnavailable(
                f"hand backend 'sharpa_sdk' needs the Sharpa Wave vendor SDK (python module "
                f"{SHARPA_SDK_MODULE!r}), which is not installed; install it from the vendor, or use "
                f"backend 'sim'"
            ) from e
        self.hand = sdk.connect(ip)
        self.side = side

    def set_targets(self, q_rad: np.ndarray) -> None:
        self.hand.set_joint_positions(np.asarray(q_rad, float).tolist())

    def read_q(self) -> np.ndarray:
        return np.asarray(self.hand.get_joint_positions(), float)

    def close(self) -> None:
        self.hand.disconnect()


HAND_BACKENDS = {"sim": SimHandBackend, "sharpa_sdk": SharpaSdkBackend}


def make_hand_backend(name: str, side: str, **kwargs) -> HandBackend:
    return lookup(HAND_BACKENDS, "hand backend", name)(side, **kwargs)


def run_hand_node(name: str, settings: HandSettings, graph: GraphConfig) -> int:
    side = settings.side
    node = Node.for_process(name, graph.run_dir)
    backend = make_hand_backend(settings.backend, side, **settings.backend_args)
    leader_subs = [node.subscribe(p, [JointCommand.TOPIC]) for p in settings.leader]
    sl = joints.hand_slice(side)
    limits = joints.JOINT_LIMITS_RAD[sl]
    target = np.clip(backend.read_q(), limits[:, 0], limits[:, 1])
    rate = settings.rate_hz
    timeout_ns = int(settings.command_timeout_s * 1e9)
    stale = {"logged": False}

    def tick() -> None:
        nonlocal target
        got = None
        for sub in leader_subs:
            sub.poll()
            g = sub.get(JointCommand.TOPIC, JointCommand)
            if g is not None and (got is None or g[1] > got[1]):
                got = g
        if got is not None and time.monotonic_ns() - got[1] < timeout_ns:
            target = np.clip(got[0].q_rad[sl], limits[:, 0], limits[:, 1])
            stale["logged"] = False
        elif got is not None and not stale["logged"]:
            stale["logged"] = True
            _log.warning("%s: leader command stale; holding the last hand target", name)
        backend.set_targets(target)
        if isinstance(backend, SimHandBackend):
            backend.advance(1.0 / rate)
        node.publish_msg(HandState(q_rad=backend.read_q(), q_target_rad=target), topic=HandState.topic(side))

    try:
        node.spin(rate, tick)
    finally:
        backend.close()
        node.close()
    return 0
