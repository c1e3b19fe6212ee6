"""Sim episodes: the streamed, crash-safe writer (used by spd-vr), the reader and the bit-exact replay.

File layout (`spd.sim_episode` v1, one HDF5 file per episode, rows = 60 Hz control ticks):

    attrs   schema, schema_version, episode_id, task_sample_json (the task registry's sample, opaque JSON),
            versions_json (software versions), state_spec (int, mjSTATE_INTEGRATION), state_layout_json
            ({component: [start, stop]} within a state row), substeps_per_tick, timestep_s, control_hz,
            model_dims_json (nq, nv, nu, na, nbody, nmocap, neq, state_size), robot_qpos_adr (56,),
            actuation (`spd_sim.actuation_name` of the scene's `SceneConfig.actuation`: "servo", the model's
            position servos took `command` as ctrl; else the controller that turned it into arm torques;
            absent in files written before it, which are "servo")
    t_ns       (N,)   int64    monotonic time of the tick [ns]                       attrs units="ns"
    command    (N, 56) float64  the command applied from this tick for `substeps_per_tick` physics steps
                               [rad]; attrs units="rad", joint_names (the 56, spd_sim.joints.JOINT_NAMES)
    state      (N, S) float64  `mj_getState(mjSTATE_INTEGRATION)` at the tick, before `command` is applied;
                               INTEGRATION includes time, qpos, qvel, act, history, qacc_warmstart, ctrl,
                               applied forces, eq_active, mocap and userdata: all that bit-exact stepping needs;
                               attrs robot_joint_names (56), robot_state_columns (56,) (the column of each
                               robot joint in a row), robot_joint_units="rad", layout
    contact    (N, 2) bool     per hand (left, right): touching any object at the tick
    reset      (N,)   bool     True where the state was set rather than reached by stepping the previous row
                               (row 0, the row after a `revert`, the first row after a pause)
    events     (E,)   {t_ns, tick, kind, detail_json}  operator events, kind in `EVENT_KINDS`
    n_rows, complete  (1,) counters: rows below `n_rows` are whole; `complete[0] == 1` is written last

Crash safety: SWMR mode, rows flushed at least every `flush_every_s` (0.5 s; by the appends, and by a
background thread when appends stop); a killed writer loses at most the rows since the last flush (< 1 s).
Such a file reads with `allow_incomplete=True`, also while the writer is still running.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import mujoco
import numpy as np

from spd_data._errors import (
    EpisodeFormatError,
    IncompleteEpisodeError,
    InvalidConfigError,
    ReplayMismatchError,
)
from spd_data._rows_h5 import RowTable, open_episode_file
from spd_data._schema import (
    EVENT_DTYPE,
    EVENT_KINDS,
    JOINT_UNITS,
    SIM_SCHEMA,
    SIM_SCHEMA_VERSION,
    check_version,
    migrate,
    write_joint_attrs,
)
from spd_sim import SERVO_ACTUATION, rates
from spd_sim.joints import JOINT_NAMES, NUM_JOINTS

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION

_STATE_BITS = sorted(
    (int(getattr(mujoco.mjtState, n)), n[len("mjSTATE_") :].lower())
    for n in dir(mujoco.mjtState)
    if n.startswith("mjSTATE_") and bin(int(getattr(mujoco.mjtState, n))).count("1") == 1
)


def state_layout(model: mujoco.MjModel, spec: int = int(STATE_SPEC)) -> dict[str, tuple[int, int]]:
    """{component: (start, stop)} of each element group inside an `mj_getState(spec)` row."""
    layout, start = {}, 0
    for bit, name in _STATE_BITS:
        if spec & bit:
            size = mujoco.mj_stateSize(model, bit)
            layout[name] = (start, start + size)
            start += size
    return layout


def software_versions(extra: dict[str, str] | None = None) -> dict[str, str]:
    """Versions of the software that shapes an episode, plus `extra` (e.g. spd-vr's own version)."""
    import spd_data
    import spd_sim

    versions = {
        "spd_data": spd_data.__version__,
        "spd_sim": spd_sim.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "h5py": h5py.__version__,
        "python": platform.python_version(),
    }
    versions.update(extra or {})
    return versions


def _model_dims(model: mujoco.MjModel) -> dict[str, int]:
    return {
        "nq": model.nq,
        "nv": model.nv,
        "nu": model.nu,
        "na": model.na,
        "nbody": model.nbody,
        "nmocap": model.nmocap,
        "neq": model.neq,
        "state_size": mujoco.mj_stateSize(model, STATE_SPEC),
    }


@dataclasses.dataclass(frozen=True)
class SimEpisodeWriterConfig:
    """Writer settings. Times in seconds."""

    flush_every_s: float = 0.5
    """At most this much wall time between flushes (checked at each append); a crash loses at most this."""
    chunk_rows: int = 60
    """HDF5 chunk length along the row axis: 1 s at 60 Hz (a full chunk also triggers a flush)."""
    compression: str | None = "lzf"
    """Fast lossless compression of the numeric datasets (h5py's built-in lzf); None for raw."""
    background_flush: bool = True
    """A thread flushes buffered rows when appends stop (pause, stall), so the 0.5 s bound always holds."""
    substeps_per_tick: int = rates.SUBSTEPS_PER_CONTROL
    """Physics steps per control tick (480 Hz / 60 Hz = 8)."""


class SimEpisodeWriter:
    """Streams one sim episode to `path` (a new `.h5` file), one row per 60 Hz control tick.

    Use as a context manager; leaving it normally writes the completion marker, leaving it by an exception
    flushes the rows but leaves the episode incomplete. Per tick, call `append(t_ns, command, data, contact)`
    with `data` holding the state at the tick *before* `command` is applied, then apply the command and step
    `substeps_per_tick` times. Call `event(kind, t_ns)` for operator events.

    Args:
        path: file to create (parent folders are made); an existing file is never overwritten.
        model: the scene model (robot + objects) the episode runs in.
        task_sample: the task registry's sample, a JSON-serialisable dict or an object with `to_json()`
            (`spd_sim.TaskSample`); stored as JSON text, opaque here.
        robot_qpos_adr: (56,) qpos addresses of the canonical joints (`spd_sim.joint_qpos_adr(model)`);
            computed from `model` when None.
        episode_id: defaults to the file stem.
        versions: extra software versions to record (merged into `software_versions()`).
        actuation: how `command` reached the actuators: `spd_sim.actuation_name(scene_config.actuation)`
            ("servo": ctrl = command, what `replay_sim_episode` reproduces; any other name: a controller
            such as spd-hw's "FollowerActuation" turned it into arm torques at its own rate).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        model: mujoco.MjModel,
        task_sample: dict[str, Any],
        *,
        robot_qpos_adr: np.ndarray | None = None,
        episode_id: str | None = None,
        versions: dict[str, str] | None = None,
        actuation: str = SERVO_ACTUATION,
        config: SimEpisodeWriterConfig = SimEpisodeWriterConfig(),
    ):
        self.path = Path(path)
        if not isinstance(actuation, str) or not actuation:
            raise InvalidConfigError(
                f"actuation must be a non-empty name (spd_sim.actuation_name), got {actuation!r}"
            )
        if self.path.exists():
            raise EpisodeFormatError(self.path, "refusing to overwrite an existing episode file")
        try:
            if hasattr(task_sample, "to_json"):  # spd_sim.TaskSample
                task_json = task_sample.to_json()
            else:
                task_json = json.dumps(task_sample, sort_keys=True)
        except TypeError as e:
            raise InvalidConfigError(f"task_sample must be JSON-serialisable: {e}") from e
        if robot_qpos_adr is None:
            from spd_sim import joint_qpos_adr

            robot_qpos_adr = joint_qpos_adr(model)
        robot_qpos_adr = np.asarray(robot_qpos_adr, dtype=np.int64)
        if robot_qpos_adr.shape != (NUM_JOINTS,):
            raise InvalidConfigError(f"robot_qpos_adr must have shape (56,), got {robot_qpos_adr.shape}")
        self.model = model
        self.config = config
        self._state = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp_ok = False
        self._f = h5py.File(self.path, "x", libver="latest")
        try:
            a = self._f.attrs
            a["schema"] = SIM_SCHEMA
            a["schema_version"] = SIM_SCHEMA_VERSION
            a["episode_id"] = episode_id or self.path.stem
            a["task_sample_json"] = task_json
            a["versions_json"] = json.dumps(software_versions(versions), sort_keys=True)
            a["state_spec"] = int(STATE_SPEC)
            a["state_layout_json"] = json.dumps(state_layout(model))
            a["substeps_per_tick"] = config.substeps_per_tick
            a["timestep_s"] = float(model.opt.timestep)
            a["control_hz"] = rates.CONTROL_HZ
            a["model_dims_json"] = json.dumps(_model_dims(model))
            a["robot_qpos_adr"] = robot_qpos_adr
            a["actuation"] = actuation
            self._rows = RowTable(
                self._f,
                {
                    "t_ns": ((), np.int64),
                    "command": ((NUM_JOINTS,), np.float64),
                    "state": ((self._state.size,), np.float64),
                    "contact": ((2,), np.bool_),
                    "reset": ((), np.bool_),
                },
                chunk_rows=config.chunk_rows,
                flush_every_s=config.flush_every_s,
                compression=config.compression,
                background_flush=config.background_flush,
            )
            self._events = self._f.create_dataset(
                "events", shape=(0,), maxshape=(None,), chunks=(64,), dtype=EVENT_DTYPE
            )
            write_joint_attrs(self._f["command"])  # units "rad", the 56 joint names
            st = self._f["state"].attrs
            st["layout"] = "mjSTATE_INTEGRATION (state_layout_json): qpos in MuJoCo units (rad, m, wxyz)"
            st["robot_joint_names"] = list(JOINT_NAMES)
            st["robot_state_columns"] = state_layout(model)["qpos"][0] + robot_qpos_adr  # of each name
            st["robot_joint_units"] = JOINT_UNITS
            self._f["t_ns"].attrs["units"] = "ns"
            self._f.swmr_mode = True
            tmp_ok = True
        finally:
            if not tmp_ok:
                self._f.close()
        self._next_reset = True
        self._last_t_ns: int | None = None
        self._closed = False

    @property
    def n_ticks(self) -> int:
        """Rows appended so far (written or buffered)."""
        return self._rows.n_written + self._rows.n_buffered

    def append(
        self,
        t_ns: int,
        command: np.ndarray,
        data: mujoco.MjData,
        contact: tuple[bool, bool] | np.ndarray,
        *,
        reset: bool = False,
    ) -> None:
        """Record one control tick: `data`'s state before `command` (56,) is applied, and the hands' contacts.

        `reset=True` marks a state that was set rather than stepped to (the first row and the row after a
        `revert` event are marked automatically).
        """
        mujoco.mj_getState(self.model, data, self._state, STATE_SPEC)
        self.append_state(t_ns, command, self._state, contact, reset=reset)

    def append_state(
        self, t_ns: int, command: np.ndarray, state: np.ndarray, contact: Any, *, reset: bool = False
    ) -> None:
        """Like `append` with a state row already taken by `mj_getState(..., mjSTATE_INTEGRATION)`."""
        if self._closed:
            raise EpisodeFormatError(self.path, "append after close")
        t_ns = int(t_ns)
        if self._last_t_ns is not None and t_ns <= self._last_t_ns:
            raise InvalidConfigError(f"t_ns must increase: {t_ns} after {self._last_t_ns}")
        command = np.asarray(command, dtype=np.float64)
        if command.shape != (NUM_JOINTS,):
            raise InvalidConfigError(f"command must have shape (56,), got {command.shape}")
        contact = np.asarray(contact, dtype=bool)
        if contact.shape != (2,):
            raise InvalidConfigError(f"contact must be (left, right), got shape {contact.shape}")
        self._last_t_ns = t_ns
        self._rows.append(
            t_ns=t_ns,
            command=command.copy(),
            state=np.array(state, dtype=np.float64),
            contact=contact,
            reset=bool(reset or self._next_reset),
        )
        self._next_reset = False

    def event(self, kind: str, t_ns: int, detail: dict[str, Any] | None = None) -> None:
        """Record an operator event at `t_ns`; `revert` and `resume` make the next row a reset row."""
        if kind not in EVENT_KINDS:
            raise InvalidConfigError(f"unknown event kind {kind!r}; valid kinds: {', '.join(EVENT_KINDS)}")
        detail_json = json.dumps(detail or {}, sort_keys=True).encode()
        if len(detail_json) > EVENT_DTYPE["detail_json"].itemsize:
            raise InvalidConfigError(f"event detail is {len(detail_json)} bytes as JSON; at most 240 fit")
        with self._rows.lock:
            row = np.array([(int(t_ns), self.n_ticks, kind.encode(), detail_json)], dtype=EVENT_DTYPE)
            n = self._events.shape[0]
            self._events.resize(n + 1, axis=0)
            self._events[n:] = row
            if kind in ("revert", "resume"):
                self._next_reset = True
            self._rows.flush()

    def flush(self) -> None:
        """Write buffered rows now (appends do this at least every `flush_every_s`)."""
        self._rows.flush()

    def close(self, *, complete: bool = True) -> None:
        """Flush; with `complete` write the completion marker last. Idempotent."""
        if self._closed:
            return
        try:
            if complete:
                self._rows.mark_complete()
            else:
                self._rows.stop()
                self._rows.flush()
        finally:
            self._closed = True
            self._f.close()

    def __enter__(self) -> SimEpisodeWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(complete=exc_type is None)


@dataclasses.dataclass(frozen=True)
class OperatorEvent:
    t_ns: int
    tick: int
    """Row index of the first tick recorded after the event."""
    kind: str
    detail: dict[str, Any]


@dataclasses.dataclass
class SimEpisode:
    """A sim episode in memory. N ticks at 60 Hz; S = state size of the scene model."""

    path: Path
    episode_id: str
    schema_version: int
    t_ns: np.ndarray
    """(N,) int64 [ns]."""
    command: np.ndarray
    """(N, 56) float64 [rad]."""
    state: np.ndarray
    """(N, S) float64, mjSTATE_INTEGRATION rows."""
    contact: np.ndarray
    """(N, 2) bool, (left, right) hand touching an object."""
    reset: np.ndarray
    """(N,) bool."""
    events: list[OperatorEvent]
    task_sample: dict[str, Any]
    versions: dict[str, str]
    state_spec: int
    state_layout: dict[str, tuple[int, int]]
    substeps_per_tick: int
    timestep_s: float
    model_dims: dict[str, int]
    robot_qpos_adr: np.ndarray
    """(56,) qpos addresses of the canonical joints."""
    complete: bool
    actuation: str = SERVO_ACTUATION
    """How `command` reached the actuators (`SimEpisodeWriter`'s `actuation`; "servo" for older files)."""

    @property
    def n_ticks(self) -> int:
        return int(self.t_ns.shape[0])

    def qpos(self) -> np.ndarray:
        """(N, nq) float64."""
        start, stop = self.state_layout["qpos"]
        return self.state[:, start:stop]

    def robot_q_rad(self) -> np.ndarray:
        """(N, 56) float64 measured joint positions in canonical order [rad]."""
        return self.qpos()[:, self.robot_qpos_adr]


def read_sim_episode(path: str | os.PathLike, *, allow_incomplete: bool = False) -> SimEpisode:
    """Read and validate a sim episode file.

    Raises `EpisodeFormatError` (naming the file and the problem) for a file that is not HDF5, truncated,
    of another schema, or inconsistent; `SchemaVersionError` for another version without migration;
    `IncompleteEpisodeError` for a file without its completion marker unless `allow_incomplete`, in which
    case the rows up to the last flush are returned.
    """
    path = Path(path)
    f = open_episode_file(path)
    try:
        with f:
            raw = _read_raw(f, path)
    except (OSError, KeyError) as e:
        raise EpisodeFormatError(path, f"corrupt or truncated sim episode: {e}") from e
    if not raw["complete"] and not allow_incomplete:
        raise IncompleteEpisodeError(
            path, f"no completion marker (writer killed or still running); {raw['n_rows']} whole rows on disk"
        )
    return _episode_from_raw(raw, path)


def _read_raw(f: h5py.File, path: Path) -> dict[str, Any]:
    a = f.attrs
    schema = _attr_str(a.get("schema"))
    if schema != SIM_SCHEMA:
        raise EpisodeFormatError(path, f"schema is {schema!r}, expected {SIM_SCHEMA!r}")
    version = int(a.get("schema_version", -1))
    check_version(str(path), SIM_SCHEMA, version, SIM_SCHEMA_VERSION)
    raw: dict[str, Any] = {k: a[k] for k in a}
    n_rows = int(f["n_rows"][0])
    raw["n_rows"] = n_rows
    raw["complete"] = bool(f["complete"][0])
    for name in ("t_ns", "command", "state", "contact", "reset"):
        ds = f[name]
        if ds.shape[0] < n_rows:
            raise EpisodeFormatError(path, f"dataset {name!r} has {ds.shape[0]} rows, n_rows says {n_rows}")
        raw[name] = ds[:n_rows]
    raw["events"] = f["events"][:]
    return migrate(raw, SIM_SCHEMA, version, SIM_SCHEMA_VERSION, str(path))


def _attr_str(value: Any) -> str | None:
    if isinstance(value, bytes):
        return value.decode()
    return None if value is None else str(value)


def _episode_from_raw(raw: dict[str, Any], path: Path) -> SimEpisode:
    t_ns = np.asarray(raw["t_ns"], dtype=np.int64)
    if t_ns.size > 1 and np.any(np.diff(t_ns) <= 0):
        i = int(np.argmax(np.diff(t_ns) <= 0))
        raise EpisodeFormatError(path, f"t_ns not strictly increasing at row {i + 1}")
    dims = json.loads(_attr_str(raw["model_dims_json"]))
    state = np.asarray(raw["state"])
    if state.shape[1] != dims["state_size"]:
        raise EpisodeFormatError(path, f"state rows have {state.shape[1]} values, model_dims says {dims}")
    events = [
        OperatorEvent(
            int(e["t_ns"]), int(e["tick"]), e["kind"].decode(), json.loads(e["detail_json"].decode())
        )
        for e in raw["events"]
    ]
    return SimEpisode(
        path=path,
        episode_id=_attr_str(raw["episode_id"]),
        schema_version=SIM_SCHEMA_VERSION,
        t_ns=t_ns,
        command=np.asarray(raw["command"]),
        state=state,
        contact=np.asarray(raw["contact"], dtype=bool),
        reset=np.asarray(raw["reset"], dtype=bool),
        events=events,
        task_sample=json.loads(_attr_str(raw["task_sample_json"])),
        versions=json.loads(_attr_str(raw["versions_json"])),
        state_spec=int(raw["state_spec"]),
        state_layout={k: tuple(v) for k, v in json.loads(_attr_str(raw["state_layout_json"])).items()},
        substeps_per_tick=int(raw["substeps_per_tick"]),
        timestep_s=float(raw["timestep_s"]),
        model_dims=dims,
        robot_qpos_adr=np.asarray(raw["robot_qpos_adr"], dtype=np.int64),
        complete=bool(raw["complete"]),
        actuation=_attr_str(raw.get("actuation")) or SERVO_ACTUATION,
    )


@dataclasses.dataclass(frozen=True)
class ReplayReport:
    """Outcome of `replay_sim_episode`: bit-exact when every stepped row equals the recorded one."""

    ticks_compared: int
    ticks_reset: int
    max_abs_diff: float
    first_mismatch_tick: int | None

    @property
    def bit_exact(self) -> bool:
        return self.first_mismatch_tick is None


ModelBuilder = Callable[[dict[str, Any]], "mujoco.MjModel | tuple[mujoco.MjModel, np.ndarray]"]


def replay_sim_episode(
    episode: SimEpisode | str | os.PathLike,
    build_model: ModelBuilder,
    *,
    strict: bool = True,
    on_tick: Callable[[int, mujoco.MjModel, mujoco.MjData], None] | None = None,
) -> ReplayReport:
    """Replay the recorded commands from the recorded states and check bit-exactness.

    `build_model(task_sample)` rebuilds the scene: it returns the MjModel, or (MjModel, initial_state) where
    the initial state (an mjSTATE_INTEGRATION row, e.g. from `spd_sim.reconstruct`) must equal row 0. Reset
    rows are loaded from the record; every other row must equal the state reached by stepping the previous
    row's command `substeps_per_tick` times, compared bit for bit (`np.array_equal`, NaNs never equal).
    `on_tick(i, model, data)` is called with the data at each tick (after the state is loaded/compared).
    With `strict`, the first mismatch raises `ReplayMismatchError` naming the file, tick and state component.
    An episode recorded with another actuation than "servo" raises `ReplayMismatchError` before any step:
    its controller wrote ctrl at its own rate from state MuJoCo's does not hold, so ctrl = command cannot
    reproduce it (its recorded states are the episode: rendering and training read those).
    """
    if not isinstance(episode, SimEpisode):
        episode = read_sim_episode(episode)
    if episode.actuation != SERVO_ACTUATION:
        raise ReplayMismatchError(
            f"{episode.path}: recorded with actuation {episode.actuation!r}, not {SERVO_ACTUATION!r}: its "
            "commands went through that controller, whose state is not in the recorded MuJoCo state, so a "
            "ctrl = command replay cannot reproduce it; its recorded states are the episode (render those)"
        )
    built = build_model(episode.task_sample)
    initial = None
    if isinstance(built, tuple):
        built, initial = built
    model = built
    dims = _model_dims(model)
    if dims != episode.model_dims:
        raise ReplayMismatchError(
            f"{episode.path}: rebuilt model dims {dims} differ from the recorded ones {episode.model_dims}"
        )
    if initial is not None and not np.array_equal(np.asarray(initial), episode.state[0]):
        raise ReplayMismatchError(f"{episode.path}: rebuilt initial state differs from row 0")
    data = mujoco.MjData(model)
    got = np.empty(dims["state_size"])
    compared = resets = 0
    max_diff = 0.0
    first: int | None = None
    for i in range(episode.n_ticks):
        if episode.reset[i] or i == 0:
            mujoco.mj_setState(model, data, episode.state[i], episode.state_spec)
            resets += 1
        else:
            mujoco.mj_getState(model, data, got, episode.state_spec)
            compared += 1
            if not np.array_equal(got, episode.state[i]):
                diff = np.abs(got - episode.state[i])
                max_diff = max(max_diff, float(np.nanmax(diff)) if np.any(np.isfinite(diff)) else np.inf)
                if first is None:
                    first = i
                    if strict:
                        j = int(np.nanargmax(diff))
                        part = next(k for k, (s, e) in episode.state_layout.items() if s <= j < e)
                        raise ReplayMismatchError(
                            f"{episode.path}: replay diverged at tick {i} in state component {part!r} "
                            f"(max |diff| {max_diff:.3g})"
                        )
                mujoco.mj_setState(model, data, episode.state[i], episode.state_spec)
        if on_tick is not None:
            on_tick(i, model, data)
        data.ctrl[:NUM_JOINTS] = episode.command[i]
        for _ in range(episode.substeps_per_tick):
            mujoco.mj_step(model, data)
    return ReplayReport(compared, resets, max_diff, first)


def new_episode_id() -> str:
    """A fresh unique episode id (uuid4 hex)."""
    return uuid.uuid4().hex
