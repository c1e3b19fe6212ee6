"""The leader process: operator input -> spd-retarget -> 56-D joint command at 60 Hz.

Inputs (each a subscription, latest value wins): `operator` (`OperatorFrame`: a replay, or a composer of
glove + headset), or `wrist_pose` (WebXR) + `glove` (Manus) + `pedal` (clutch button).

Modes (`params["mode"]`):
    auto            (default) a frame carrying `q_target_rad` is published as is (a replayed stream of joint
                    targets: the graph runs without a retargeter); otherwise the retargeter runs
    retarget        always the retargeter (`RetargeterSeam`: `spd_retarget.Retargeter`)
    stream_targets  only frames' `q_target_rad`
Every command is clipped into `JOINT_LIMITS_RAD`. When the operator input is older than
`input_timeout_s` the leader publishes nothing, so the followers' watchdogs take the arms to the safe state.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from spd_hw._errors import BackendUnavailable, ConfigError
from spd_hw._launcher import GraphConfig
from spd_hw._messages import GloveFrame, JointCommand, OperatorFrame, PedalState, WristPoses
from spd_hw._node import Node
from spd_sim import joints
from spd_sim.rates import CONTROL_HZ

_log = logging.getLogger(__name__)
MODES = ("auto", "retarget", "stream_targets")


class RetargeterSeam:
    """The leader's only contact with spd-retarget: wrist poses + keypoints + clutch -> (56,) targets."""

    def __init__(self):
        try:
            from spd_retarget import HandInput, Retargeter
        except ImportError as e:
            raise BackendUnavailable(
                f"spd_retarget.Retargeter is not importable ({e}); use a replayed stream carrying "
                f"q_target_rad (leader mode 'auto' or 'stream_targets')"
            ) from e
        self._input = HandInput
        self.retargeter = Retargeter()

    def tick(
        self,
        wrist_pos_m: np.ndarray,
        wrist_xyzw: np.ndarray,
        keypoints_m: np.ndarray,
        clutch: bool,
        valid: np.ndarray | None = None,
    ) -> np.ndarray:
        """(2, 3), (2, 4) x-y-z-w tracking frame, (2, 25, 3) (NaN = untracked) -> (56,) [rad]."""
        inputs = {}
        for k, side in enumerate(joints.SIDES):
            if valid is not None and not valid[k]:
                inputs[side] = None
                continue
            kp = keypoints_m[k]
            inputs[side] = self._input(
                np.asarray(wrist_pos_m[k]),
                np.asarray(wrist_xyzw[k]),
                None if not np.all(np.isfinite(kp)) else np.asarray(kp),
            )
        return self.retargeter.tick(inputs, bool(clutch)).q_rad


def run_leader_node(name: str, params: dict, graph: GraphConfig) -> int:
    mode = params.get("mode", "auto")
    if mode not in MODES:
        raise ConfigError(f"leader mode {mode!r}; choose one of {MODES}")
    node = Node(name, graph.run_dir)
    node.install_signal_handlers()
    node.bind()
    op = node.subscribe(params["operator"], [OperatorFrame.TOPIC]) if params.get("operator") else None
    wx = node.subscribe(params["webxr"], [WristPoses.TOPIC]) if params.get("webxr") else None
    gl = node.subscribe(params["glove"], [GloveFrame.TOPIC]) if params.get("glove") else None
    pd = node.subscribe(params["pedal"], [PedalState.TOPIC]) if params.get("pedal") else None
    if op is None and wx is None:
        raise ConfigError("the leader needs an 'operator' or a 'webxr' publisher")
    timeout_ns = int(float(params.get("input_timeout_s", 0.25)) * 1e9)
    seam: RetargeterSeam | None = None
    if mode == "retarget":
        seam = RetargeterSeam()
    counts = {"commands": 0, "retargeted": 0, "direct": 0, "stale": 0}

    def retarget(*args) -> np.ndarray:
        nonlocal seam
        if seam is None:
            seam = RetargeterSeam()
        counts["retargeted"] += 1
        return seam.tick(*args)

    def tick() -> None:
        now = time.monotonic_ns()
        for sub in (op, wx, gl, pd):
            if sub is not None:
                sub.poll()
        q = None
        got = op.get(OperatorFrame.TOPIC, OperatorFrame) if op else None
        if got is not None and now - got[1] < timeout_ns:
            frame = got[0]
            if frame.q_target_rad is not None and mode in ("auto", "stream_targets"):
                q = frame.q_target_rad
                counts["direct"] += 1
            elif mode != "stream_targets":
                q = retarget(frame.wrist_pos_m, frame.wrist_xyzw, frame.keypoints_m, bool(frame.clutch))
        elif wx is not None:
            poses = wx.get(WristPoses.TOPIC, WristPoses)
            if poses is not None and now - poses[1] < timeout_ns:
                g = gl.get(GloveFrame.TOPIC, GloveFrame) if gl else None
                keypoints = g[0].keypoints_m if g and now - g[1] < timeout_ns else np.full((2, 25, 3), np.nan)
                p = pd.get(PedalState.TOPIC, PedalState) if pd else None
                clutch = bool(p[0].buttons[1]) if p else False
                q = retarget(poses[0].wrist_pos_m, poses[0].wrist_xyzw, keypoints, clutch, poses[0].valid)
        if q is None:
            counts["stale"] += 1
            return
        node.publish_msg(JointCommand(q_rad=joints.clip_to_limits(np.asarray(q, float))))
        counts["commands"] += 1

    node.stats_hook = lambda: dict(counts)
    node.spin(float(params.get("rate_hz", CONTROL_HZ)), tick)
    node.close()
    return 0
