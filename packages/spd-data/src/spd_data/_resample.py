"""Resampling of every stream onto the 30 Hz training grid from each stream's own recorded timestamps.

The rule (documented in README.md, tested in tests/test_resample.py):

* Grid: `t_k = t_start + floor(k * 1e9 / 30)` ns for k = 0 .. K-1, from the latest stream start to the
  earliest stream end (every grid time has a sample at or before it in every stream).
* `hold` (default; commands, camera frames, contact flags): the latest sample at or before `t_k`. A command
  holds until the next one and a frame is what a camera last delivered, so this is exact, not an estimate.
* `linear_causal` (joint measurements `q_rad`): the line through the latest two samples at or before `t_k`,
  followed from the latest sample for h = min(t_k - t_latest, period - 1 ns): causal first-order
  extrapolation over less than one period of the stream (`MAX_EXTRAPOLATION_PERIODS`), never more, however
  late `t_k` falls. It uses no future sample and removes hold's lag bias of ~v*dt/2 on moving joints (up to
  8.3 ms of staleness at 120 Hz). It applies only where the two samples are 0.5 to `max_gap_periods`
  periods apart and the latest is at most `HOLD_AFTER_PERIODS` (1.5) periods old (else hold), so a dropout
  or a doubled stamp never amplifies noise. The period is the stream's own recorded rate (`rate_hz` of its
  file), given by the caller: it is never estimated from the samples (which would read future intervals).
* Camera frames are held; a frame older than `CAMERA_STALE_PERIODS` (1.5) periods of its camera's recorded
  rate at a grid time (50 ms at 30 fps: a dropped frame) is flagged stale. `GridEpisode.frame_age_ns` and
  `frame_stale` carry, per camera, the age of the held frame and that flag at every grid step, and the
  training files store them (`frame_age_ns/<camera>`, `frame_stale/<camera>`).
* Time comes only from `t_ns`; sample indices are never used as time. `tolerance_ns` (0 for real streams)
  lets a sample stamped up to that much after `t_k` count as at `t_k`: sim ticks stamped k * 16_666_667 ns
  land 1 ns after the 30 Hz grid, which is timestamp rounding, not latency.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from spd_data._errors import InvalidConfigError
from spd_sim.rates import TRAIN_HZ

Method = Literal["hold", "linear_causal"]
METHODS: tuple[str, ...] = ("hold", "linear_causal")

MAX_EXTRAPOLATION_PERIODS = 1.0
"""`linear_causal` follows the line for less than this many periods past the latest sample (period - 1 ns)."""
HOLD_AFTER_PERIODS = 1.5
"""`linear_causal` holds instead when the latest sample is older than this many periods (a dropout)."""
CAMERA_STALE_PERIODS = 1.5
"""A held camera frame older than this many periods of its camera's recorded rate is flagged stale."""


def training_grid(
    starts_ns: list[int] | np.ndarray, ends_ns: list[int] | np.ndarray, hz: int = TRAIN_HZ
) -> np.ndarray:
    """(K,) int64 grid times [ns] from max(starts) to min(ends) inclusive at `hz`; empty if they don't overlap."""
    start, end = int(np.max(starts_ns)), int(np.min(ends_ns))
    if end < start:
        return np.zeros(0, np.int64)
    n = (end - start) * hz // 10**9 + 1
    k = np.arange(n, dtype=np.int64)
    return start + (k * 10**9) // hz


def latest_index(t_ns: np.ndarray, grid_ns: np.ndarray, tolerance_ns: int = 0) -> np.ndarray:
    """(K,) index of the latest sample with `t_ns <= grid + tolerance_ns`; raises if a grid time precedes
    every sample."""
    idx = np.searchsorted(t_ns, np.asarray(grid_ns) + tolerance_ns, side="right") - 1
    if idx.size and idx[0] < 0:
        raise InvalidConfigError(
            f"grid time {int(grid_ns[0])} ns precedes the stream's first sample {int(t_ns[0])} ns"
        )
    return idx


def resample(
    t_ns: np.ndarray,
    values: np.ndarray,
    grid_ns: np.ndarray,
    method: Method = "hold",
    *,
    tolerance_ns: int = 0,
    nominal_period_ns: float | None = None,
    max_gap_periods: float = 2.0,
) -> np.ndarray:
    """Resample (N, ...) `values` stamped `t_ns` (N,) onto `grid_ns` (K,) -> (K, ...) by `method`.

    `nominal_period_ns`: the stream's period from its recorded rate (1e9 / rate_hz); `linear_causal` needs it.
    """
    if method not in METHODS:
        raise InvalidConfigError(f"unknown resampling method {method!r}; valid methods: {', '.join(METHODS)}")
    if method == "linear_causal" and (nominal_period_ns is None or not nominal_period_ns > 0):
        raise InvalidConfigError(
            "linear_causal needs the stream's period: pass nominal_period_ns = 1e9 / rate_hz (the stream's "
            f"recorded rate), got {nominal_period_ns!r}"
        )
    t_ns = np.asarray(t_ns, dtype=np.int64)
    values = np.asarray(values)
    if values.shape[0] != t_ns.shape[0]:
        raise InvalidConfigError(f"{values.shape[0]} values for {t_ns.shape[0]} timestamps")
    i = latest_index(t_ns, grid_ns, tolerance_ns)
    held = values[i]
    if method == "hold":
        return held
    prev = np.maximum(i - 1, 0)
    dt_ns = (t_ns[i] - t_ns[prev]).astype(np.float64)
    since_ns = (np.asarray(grid_ns) - t_ns[i]).astype(np.float64)
    # extrapolate only from a regular pair of recent samples: no dropout, no near-duplicate stamps
    ok = (
        (i > 0)
        & (dt_ns >= 0.5 * nominal_period_ns)
        & (dt_ns < max_gap_periods * nominal_period_ns)
        & (since_ns <= HOLD_AFTER_PERIODS * nominal_period_ns)
    )
    horizon_ns = np.minimum(since_ns, np.floor(MAX_EXTRAPOLATION_PERIODS * nominal_period_ns) - 1.0)
    frac = np.where(ok, horizon_ns / np.where(ok, dt_ns, 1.0), 0.0)
    frac = frac.reshape(frac.shape + (1,) * (values.ndim - 1))
    out = held.astype(np.float64) + frac * (held.astype(np.float64) - values[prev].astype(np.float64))
    return out.astype(values.dtype) if np.issubdtype(values.dtype, np.floating) else out


SIM_TOLERANCE_NS = 1_000_000
"""Timestamp rounding allowed on sim ticks (1 ms, far below a 16.7 ms tick): see the module docstring."""

JOINT_METHOD: Method = "linear_causal"
"""Method for measured joint streams (arm and hand `q_rad`)."""


@dataclasses.dataclass
class GridEpisode:
    """One episode on the 30 Hz grid. T grid steps."""

    episode_id: str
    source_kind: str
    """"sim" or "real"."""
    source_path: str
    t_ns: np.ndarray
    """(T,) int64 grid times [ns]."""
    q_rad: np.ndarray
    """(T, 56) float64 measured joint positions [rad] (proprioception)."""
    command: np.ndarray
    """(T, 56) float64 command in effect at each step [rad] (the action)."""
    contact: np.ndarray | None
    """(T, 2) bool per hand (left, right), or None where not recorded (real episodes)."""
    source_index: dict[str, np.ndarray]
    """sim: {"tick": (T,) row of the sim episode}; real: {camera name: (T,) frame index of its stream}."""
    scene: str = ""
    task: str = ""
    frame_age_ns: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    """real: {camera name: (T,) int64 age of the held frame at each grid time [ns]}; sim: empty."""
    frame_stale_limit_ns: dict[str, int] = dataclasses.field(default_factory=dict)
    """real: {camera name: CAMERA_STALE_PERIODS periods of its recorded rate [ns]}."""
    task_sample: dict | None = None
    """sim: the episode's task sample (scene, task, seed and every randomised value); real: None."""
    prompt: str = ""
    """real: episode.json's "prompt" (the instruction the operator followed), if recorded."""

    @property
    def frame_stale(self) -> dict[str, np.ndarray]:
        """{camera name: (T,) bool}: the held frame is older than its camera's limit (`frame_age_ns`)."""
        return {c: age > self.frame_stale_limit_ns[c] for c, age in self.frame_age_ns.items()}

    @property
    def n_steps(self) -> int:
        return int(self.t_ns.shape[0])

    def slice(self, start: int, stop: int, episode_id: str) -> GridEpisode:
        """Steps [start, stop) as a new episode."""
        return dataclasses.replace(
            self,
            episode_id=episode_id,
            t_ns=self.t_ns[start:stop],
            q_rad=self.q_rad[start:stop],
            command=self.command[start:stop],
            contact=None if self.contact is None else self.contact[start:stop],
            source_index={k: v[start:stop] for k, v in self.source_index.items()},
            frame_age_ns={k: v[start:stop] for k, v in self.frame_age_ns.items()},
        )


def _scene_task(sample: dict) -> tuple[str, str]:
    return str(sample.get("scene", "")), str(sample.get("task", ""))


def grid_sim_episode(episode, hz: int = TRAIN_HZ) -> GridEpisode:
    """A `SimEpisode` on the 30 Hz grid: rows by hold from their tick timestamps (1 ms rounding allowed)."""
    t = episode.t_ns
    grid = training_grid([t[0]], [t[-1] + SIM_TOLERANCE_NS], hz)
    grid = grid[grid <= t[-1] + SIM_TOLERANCE_NS]
    tick = latest_index(t, grid, SIM_TOLERANCE_NS)
    scene, task = _scene_task(episode.task_sample)
    return GridEpisode(
        episode_id=episode.episode_id,
        source_kind="sim",
        source_path=str(episode.path),
        t_ns=grid,
        q_rad=episode.robot_q_rad()[tick],
        command=episode.command[tick],
        contact=episode.contact[tick],
        source_index={"tick": tick},
        scene=scene,
        task=task,
        task_sample=dict(episode.task_sample),
    )


def grid_real_episode(episode, hz: int = TRAIN_HZ, joint_method: Method = JOINT_METHOD) -> GridEpisode:
    """A `RealEpisode` on the 30 Hz grid: joints by `joint_method` at each stream's recorded rate, commands
    and frames by hold (with each held frame's age and staleness flag)."""
    from spd_data._schema import CAMERA_STREAMS
    from spd_sim import joints

    streams = episode.streams
    grid = training_grid([s.t_ns[0] for s in streams.values()], [s.t_ns[-1] for s in streams.values()], hz)
    if grid.size == 0:
        from spd_data._errors import EpisodeFormatError

        raise EpisodeFormatError(episode.path, "streams do not overlap in time")
    q = np.zeros((grid.size, joints.NUM_JOINTS))
    for part, sl in joints.SLICES.items():
        s = streams[part]
        q[:, sl] = resample(
            s.t_ns,
            s.data["q_rad"],
            grid,
            joint_method,
            nominal_period_ns=1e9 / float(s.rate_hz),
        )
    cmd = streams["command"]
    frames, ages, limits = {}, {}, {}
    for cam, stream in CAMERA_STREAMS.items():
        if stream in streams:
            s = streams[stream]
            frames[cam] = latest_index(s.t_ns, grid)
            ages[cam] = (grid - s.t_ns[frames[cam]]).astype(np.int64)
            limits[cam] = round(CAMERA_STALE_PERIODS * 1e9 / float(s.rate_hz))
    return GridEpisode(
        episode_id=episode.episode_id,
        source_kind="real",
        source_path=str(episode.path),
        t_ns=grid,
        q_rad=q,
        command=resample(cmd.t_ns, cmd.data["command"], grid, "hold"),
        contact=None,
        source_index=frames,
        scene=str(episode.metadata.get("scene", "")),
        task=str(episode.metadata.get("task", "")),
        prompt=str(episode.metadata.get("prompt", "")),
        frame_age_ns=ages,
        frame_stale_limit_ns=limits,
    )
