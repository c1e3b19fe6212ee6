"""The leader process: operator input -> spd-retarget -> 56-D joint command at 60 Hz.

Inputs (each a subscription, latest value wins): `operator` (`OperatorFrame`: a replay, or a composer of
glove + headset), or `wrist_pose` (WebXR) + `glove` (Manus) + `pedal` (clutch button).

Modes (`LeaderSettings.mode`):
    auto            (default) a frame carrying `q_target_rad` is published as is (a replayed stream of joint
                    targets: the graph runs without a retargeter); otherwise the retargeter runs
    retarget        always the retargeter (`spd_retarget.Retargeter`)
    stream_targets  only frames' `q_target_rad`
The leader does not clip: the retargeter's targets are inside `JOINT_LIMITS_RAD` by its contract, and the
followers own the limits for whatever reaches them (`spd_hw._follower`: arm joints, shrunk by a margin, before
anything goes to CAN; `spd_hw._hand`: hand joints, before the hand backend). When the operator input is older
than `input_timeout_s` the leader publishes nothing, so the followers' watchdogs take the arms to the safe
state. The retargeter applies the operator's finger calibration (`LeaderSettings.operator_calibration`, a
file written by `spd calibrate`; the nominal map when unset).
"""

from __future__ import annotations

import logging
import time

import numpy as np

from spd_hw._launcher import GraphConfig
from spd_hw._messages import GloveFrame, JointCommand, OperatorFrame, PedalState, WristPoses
from spd_hw._node import Node
from spd_hw._node_settings import LeaderSettings
from spd_retarget import HandInput, Retargeter, read_operator_calibration
from spd_sim import joints

_log = logging.getLogger(__name__)


def retarget_tick(
    retargeter: Retargeter,
    wrist_pos_m: np.ndarray,
    wrist_xyzw: np.ndarray,
    keypoints_m: np.ndarray,
    clutch: bool,
    valid: np.ndarray | None = None,
) -> np.ndarray:
    """(2, 3), (2, 4) x-y-z-w tracking frame, (2, 25, 3) (NaN = untracked) -> (56,) [rad] targets."""
    inputs = {}
    for k, side in enumerate(joints.SIDES):
        if valid is not None and not valid[k]:
            inputs[side] = None
            continue
        kp = keypoints_m[k]
        inputs[side] = HandInput(
            np.asarray(wrist_pos_m[k]),
            np.asarray(wrist_xyzw[k]),
            None if not np.all(np.isfinite(kp)) else np.asarray(kp),
        )
    return retargeter.tick(inputs, bool(clutch)).q_rad


def leader_retargeter(settings: LeaderSettings) -> Retargeter:
    """The leader's retargeter, with the operator's calibration when the settings name one."""
    if settings.operator_calibration is None:
        return Retargeter()
    calibration = read_operator_calibration(settings.operator_calibration)
    _log.info(
        "leader: operator %s calibration %s (sha256 %s)",
        calibration.operator,
        settings.operator_calibration,
        calibration.sha256[:12],
    )
    return Retargeter(calibrations=calibration.hands)


def run_leader_node(name: str, settings: LeaderSettings, graph: GraphConfig) -> int:
    mode = settings.mode
    node = Node.for_process(name, graph.run_dir)

    def sub(publisher: str | None, topic: str):
        return node.subscribe(publisher, [topic]) if publisher else None

    op = sub(settings.operator, OperatorFrame.TOPIC)
    wx = sub(settings.webxr, WristPoses.TOPIC)
    gl = sub(settings.glove, GloveFrame.TOPIC)
    pd = sub(settings.pedal, PedalState.TOPIC)
    timeout_ns = int(settings.input_timeout_s * 1e9)
    retargeter: Retargeter | None = leader_retargeter(settings) if mode == "retarget" else None
    counts = {"commands": 0, "retargeted": 0, "direct": 0, "stale": 0}

    def retarget(*args) -> np.ndarray:
        nonlocal retargeter
        if retargeter is None:
            retargeter = leader_retargeter(settings)
        counts["retargeted"] += 1
        return retarget_tick(retargeter, *args)

    def tick() -> None:
        now = time.monotonic_ns()
        for s in (op, wx, gl, pd):
            if s is not None:
                s.poll()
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
                clutch = p[0].pressed("clutch") if p else False
                q = retarget(poses[0].wrist_pos_m, poses[0].wrist_xyzw, keypoints, clutch, poses[0].valid)
        if q is None:
            counts["stale"] += 1
            return
        q = np.asarray(q, float)
        if q.shape != (56,) or not np.all(np.isfinite(q)):  # the first boundary that sees a bad retarget
            counts["rejected_non_finite"] = counts.get("rejected_non_finite", 0) + 1
            if counts["rejected_non_finite"] in (1, 100, 10_000):
                _log.error(
                    "leader: not publishing a command of shape %s with NaN/inf (#%d; the arms hold the last good one)",
                    q.shape,
                    counts["rejected_non_finite"],
                )
            return
        node.publish_msg(JointCommand(q_rad=q))
        counts["commands"] += 1

    node.stats_hook = lambda: dict(counts)
    node.spin(settings.rate_hz, tick)
    node.close()
    return 0
