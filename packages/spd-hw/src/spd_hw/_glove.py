"""Manus gloves: 25 keypoints per hand. An SDK seam and a replay source, and the glove process.

Sources (`GLOVE_SOURCES`), each `read() -> (2, 25, 3)` keypoints [m] (left, right; NaN = not tracked):
    manus   the Manus SDK through its Python binding (module `MANUS_SDK_MODULE`), imported only when chosen;
            `BackendUnavailable` names what to install when it is absent.
    replay  the `keypoints_m` of a recorded operator stream (`spd_hw._operator_replay`), looped by time.
The glove process publishes `glove` (`GloveFrame`) at 60 Hz.
"""

from __future__ import annotations

import importlib
import time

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
