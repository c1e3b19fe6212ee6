"""A recorded operator stream (`operator.h5`) and the process that replays it as `operator` at 60 Hz.

File layout (same conventions as the recorder's streams): attrs `schema="spd.operator_stream"`,
`schema_version=1`, `rate_hz`; datasets `t_ns (N,) int64`, `wrist_pos_m (N, 2, 3)`, `wrist_xyzw (N, 2, 4)`
(tracking frame, see `messages.OperatorFrame`), `keypoints_m (N, 2, 25, 3)` (NaN = not tracked),
`clutch (N,) bool`, optional `q_target_rad (N, 56)`: joint targets the leader may publish directly.

`synthetic_operator_stream` makes a stream for sim teleop and tests: the wrists trace slow circles with the
clutch held, and `q_target_rad` moves every arm joint and finger smoothly about the home pose (inside the
joint limits at the default `amplitude_rad`; it is not clipped: the followers own the limits).
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time

import h5py
import numpy as np

import spd_sim
from spd_hw._errors import SpdHwError
from spd_hw._launcher import GraphConfig
from spd_hw._messages import NUM_KEYPOINTS, OperatorFrame
from spd_hw._node import Node
from spd_hw._node_settings import OperatorReplaySettings
from spd_sim import joints
from spd_sim.rates import CONTROL_HZ

_log = logging.getLogger(__name__)
SCHEMA = "spd.operator_stream"
SCHEMA_VERSION = 1


@dataclasses.dataclass
class OperatorStream:
    """N samples; see the module docstring for shapes."""

    t_ns: np.ndarray
    wrist_pos_m: np.ndarray
    wrist_xyzw: np.ndarray
    keypoints_m: np.ndarray
    clutch: np.ndarray
    q_target_rad: np.ndarray | None = None
    rate_hz: float = CONTROL_HZ

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def frame(self, i: int) -> OperatorFrame:
        return OperatorFrame(
            wrist_pos_m=self.wrist_pos_m[i],
            wrist_xyzw=self.wrist_xyzw[i],
            keypoints_m=self.keypoints_m[i],
            clutch=np.bool_(self.clutch[i]),
            q_target_rad=None if self.q_target_rad is None else self.q_target_rad[i],
        )


def synthetic_operator_stream(
    duration_s: float = 10.0, rate_hz: float = CONTROL_HZ, amplitude_rad: float = 0.25, period_s: float = 4.0
) -> OperatorStream:
    n = max(1, int(duration_s * rate_hz))
    t_s = np.arange(n) / rate_hz
    phase = 2 * np.pi * t_s / period_s
    home = spd_sim.home_qpos()
    q = np.repeat(home[None], n, axis=0)
    for side in joints.SIDES:
        sl = joints.arm_slice(side)
        q[:, sl] += amplitude_rad * np.sin(phase)[:, None] * np.array([1.0, 0.6, -0.6, 0.8, 1.0, 1.0])
        hs = joints.hand_slice(side)
        lo, hi = joints.JOINT_LIMITS_RAD[hs, 0], joints.JOINT_LIMITS_RAD[hs, 1]
        q[:, hs] = lo + (hi - lo) * (0.3 + 0.2 * np.sin(phase)[:, None])
    wrist = np.zeros((n, 2, 3))
    for k, y in enumerate((-0.2, 0.2)):  # left hand to the operator's left (-x in WebXR is left)
        wrist[:, k] = np.stack([y + 0.05 * np.cos(phase), 1.1 + 0.05 * np.sin(phase), -0.3 + 0 * t_s], axis=1)
    xyzw = np.zeros((n, 2, 4))
    xyzw[..., 3] = 1.0
    return OperatorStream(
        t_ns=(t_s * 1e9).astype(np.int64),
        wrist_pos_m=wrist,
        wrist_xyzw=xyzw,
        keypoints_m=np.full((n, 2, NUM_KEYPOINTS, 3), np.nan),
        clutch=np.ones(n, bool),
        q_target_rad=q,
        rate_hz=rate_hz,
    )


def write_operator_stream(path: str | os.PathLike, stream: OperatorStream) -> None:
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = SCHEMA
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["rate_hz"] = stream.rate_hz
        for name in ("t_ns", "wrist_pos_m", "wrist_xyzw", "keypoints_m", "clutch", "q_target_rad"):
            value = getattr(stream, name)
            if value is not None:
                f.create_dataset(name, data=value)


def read_operator_stream(path: str | os.PathLike) -> OperatorStream:
    try:
        f = h5py.File(path, "r")
    except OSError as e:
        raise SpdHwError(f"cannot read operator stream {path}: {e}") from e
    with f:
        if f.attrs.get("schema") != SCHEMA:
            raise SpdHwError(f"{path}: schema {f.attrs.get('schema')!r}, expected {SCHEMA!r}")
        missing = [k for k in ("t_ns", "wrist_pos_m", "wrist_xyzw", "keypoints_m", "clutch") if k not in f]
        if missing:
            raise SpdHwError(f"{path}: missing datasets {missing}")
        s = OperatorStream(
            t_ns=f["t_ns"][:],
            wrist_pos_m=f["wrist_pos_m"][:],
            wrist_xyzw=f["wrist_xyzw"][:],
            keypoints_m=f["keypoints_m"][:],
            clutch=f["clutch"][:].astype(bool),
            q_target_rad=f["q_target_rad"][:] if "q_target_rad" in f else None,
            rate_hz=float(f.attrs["rate_hz"]),
        )
    n = len(s)
    if n == 0 or s.wrist_pos_m.shape != (n, 2, 3) or s.keypoints_m.shape != (n, 2, NUM_KEYPOINTS, 3):
        raise SpdHwError(f"{path}: inconsistent or empty datasets")
    if s.q_target_rad is not None and s.q_target_rad.shape != (n, joints.NUM_JOINTS):
        raise SpdHwError(f"{path}: q_target_rad has shape {s.q_target_rad.shape}, expected ({n}, 56)")
    return s


def run_operator_replay_node(name: str, settings: OperatorReplaySettings, graph: GraphConfig) -> int:
    node = Node.for_process(name, graph.run_dir)
    path = settings.path
    stream = read_operator_stream(path) if path else synthetic_operator_stream(settings.duration_s)
    loop = settings.loop
    rate = settings.rate_hz or stream.rate_hz
    t0 = time.monotonic_ns()
    state = {"done": False}

    def tick() -> None:
        # Index by elapsed time against the recorded t_ns (never by tick count).
        elapsed = time.monotonic_ns() - t0
        span = int(stream.t_ns[-1] - stream.t_ns[0]) + int(1e9 / stream.rate_hz)
        if elapsed >= span and not loop:
            if not state["done"]:
                _log.info("%s: stream finished", name)
                state["done"] = True
            return
        i = int(np.searchsorted(stream.t_ns - stream.t_ns[0], elapsed % span, side="right")) - 1
        node.publish_msg(stream.frame(max(i, 0)))

    node.spin(rate, tick)
    node.close()
    return 0
