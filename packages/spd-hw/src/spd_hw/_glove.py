"""Manus gloves: 25 keypoints per hand. An SDK seam and a replay source, and the glove process.

Sources (`GLOVE_SOURCES`), each `read() -> (2, 25, 3)` keypoints [m] (left, right; NaN = not tracked):
    manus   the Manus SDK through its Python binding (module `MANUS_SDK_MODULE`), imported only when chosen;
            `BackendUnavailable` names what to install when it is absent.
    replay  the `keypoints_m` of a recorded operator stream (`spd_hw._operator_replay`), looped by time.
The glove process publishes `glove` (`GloveFrame`) at 60 Hz. `calibrate_with_gloves` runs spd-retarget's
guided finger-calibration routine on a glove source (`spd calibrate --source glove`), prompting in the terminal.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable

import numpy as np

from spd_hw._errors import BackendUnavailable, lookup
from spd_hw._launcher import GraphConfig
from spd_hw._messages import NUM_KEYPOINTS, GloveFrame
from spd_hw._node import Node
from spd_hw._node_settings import GloveSettings
from spd_hw._operator_replay import read_operator_stream

MANUS_SDK_MODULE = "manus_sdk"


class ManusGlove:
    """Adapter over the Manus SDK binding: `connect()`, `keypoints(side) -> (25, 3)` [m]."""

    def __init__(self):
        try:
            sdk = importlib.import_module(MANUS_SDK_MODULE)
        except ImportError as e:
            raise BackendUnavailable(
                f"glove source 'manus' needs the Manus SDK Python binding (module {MANUS_SDK_MODULE!r}), which is "
                f"not installed; install it from Manus, or use source 'replay'"
            ) from e
        self.client = sdk.connect()

    def read(self) -> np.ndarray:
        out = np.full((2, NUM_KEYPOINTS, 3), np.nan)
        for k, side in enumerate(("left", "right")):
            kp = self.client.keypoints(side)
            if kp is not None:
                out[k] = np.asarray(kp, float).reshape(NUM_KEYPOINTS, 3)
        return out


class GloveReplay:
    def __init__(self, path: str):
        self.stream = read_operator_stream(path)
        self.t0_ns = time.monotonic_ns()

    def read(self) -> np.ndarray:
        t = self.stream.t_ns - self.stream.t_ns[0]
        span = int(t[-1]) + int(1e9 / self.stream.rate_hz)
        i = int(np.searchsorted(t, (time.monotonic_ns() - self.t0_ns) % span, side="right")) - 1
        return self.stream.keypoints_m[max(i, 0)]


GLOVE_SOURCES = {"manus": ManusGlove, "replay": GloveReplay}


def make_glove(source: str, **kwargs):
    return lookup(GLOVE_SOURCES, "glove source", source)(**kwargs)


def run_glove_node(name: str, settings: GloveSettings, graph: GraphConfig) -> int:
    node = Node.for_process(name, graph.run_dir)
    glove = make_glove(settings.source, **settings.source_args)
    node.spin(settings.rate_hz, lambda: node.publish_msg(GloveFrame(glove.read())))
    node.close()
    return 0


def calibrate_with_gloves(
    operator: str,
    source: str = "manus",
    source_args: dict | None = None,
    routine_config=None,
    *,
    rate_hz: float = 60.0,
    timeout_s: float | None = None,
    on_prompt: Callable[[str], None] = print,
):
    """Run spd-retarget's `CalibrationRoutine` on glove frames read at `rate_hz`; returns its
    `CalibrationResult`. Keypoints are read in the convention the leader's retargeter reads glove frames in
    (`RetargeterConfig.keypoint_convention`), so the fitted map is the one the leader applies. A hand with
    any NaN keypoint counts as untracked. `timeout_s` bounds the routine (`TimeoutError` naming the pose)."""
    from spd_retarget import CalibrationRoutine, CalibrationRoutineConfig, RetargeterConfig

    glove = make_glove(source, **(source_args or {}))
    routine = CalibrationRoutine(
        operator, RetargeterConfig().keypoint_convention, routine_config or CalibrationRoutineConfig()
    )
    on_prompt(routine.prompt)
    t0 = time.monotonic()
    period_s = 1.0 / rate_hz
    next_t = t0
    while not routine.done:
        now = time.monotonic()
        if timeout_s is not None and now - t0 > timeout_s:
            raise TimeoutError(f"glove calibration timed out after {timeout_s} s at pose {routine.pose!r}")
        frame = glove.read()
        keypoints = {
            side: (frame[k] if np.all(np.isfinite(frame[k])) else None)
            for k, side in enumerate(("left", "right"))
        }
        new = routine.add_frame(now, keypoints)
        if new is not None:
            on_prompt(new)
        next_t += period_s
        time.sleep(max(0.0, next_t - time.monotonic()))
    return routine.fit()
