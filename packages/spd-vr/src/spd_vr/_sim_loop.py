"""The physics thread: MuJoCo at 480 Hz in real time, with a 60 Hz control / stream / record tick.

Each tick (every 1/60 s on an absolute schedule; a late tick is not caught up):
    1. run queued pedal actions (`spd_vr._pedal`) against the `Collection`
    2. take the latest `HandsMessage` of the source in control (older than `hand_timeout_s`: none -> the
       retargeter holds the robot); see "Input sources" below
    3. spd-retarget: wrists (clutch engaged while running) + fingers -> the 56 position targets
    4. record the row (state before the command, hand contacts) through spd-data's writer
    5. `Scene.step`: 8 physics steps (MuJoCo releases the GIL inside mj_step, so the I/O thread runs)
    6. encode POSES and hand it, with any cues, to `on_tick` (the server broadcasts on its own thread)

Paused: no stepping and no recording; poses keep streaming and the retargeter's clutch is disengaged, so
resuming never jumps. No fresh hand frame (client silent or gone): the last targets are applied unchanged,
the clutch is disengaged, and the sim keeps running. Only this thread touches the scene; other threads talk to
it through `submit_hands` and `submit_action`, which are thread-safe.

Input sources (`INPUT_SOURCES`): one drives the robot at a time. The headset (the WebXR page) is in control while it
has sent a frame within `source_release_s`, tracked or not: a frame gap or a hand leaving the cameras' view
for a moment holds the robot rather than handing it to anything else. The debug view's gizmos drive only while no headset does,
or after `hand_over("gizmos")` (the debug view's button); `hand_over("headset")` gives control back. Frames of
the source not in control are dropped. A change of source disengages the clutch, so the robot never jumps.
"""

from __future__ import annotations

import collections
import concurrent.futures
import dataclasses
import queue
import threading
import time
from collections.abc import Callable

import numpy as np

from spd_retarget import HandInput, Retargeter
from spd_sim import body_meshes, joints, mesh_textures
from spd_sim.rates import CONTROL_DT_S
from spd_vr import _pedal as pedal
from spd_vr._collection_session import ActionOutcome, Collection, hand_contacts
from spd_vr._errors import InvalidConfigError
from spd_vr._frames import WorldPlacement
from spd_vr._messages import (
    BodyInfo,
    Cue,
    HandsMessage,
    MeshMessage,
    MeshPart,
    PoseFlags,
    PosesMessage,
    SceneInfo,
    Status,
    TextureKind,
    TextureMessage,
)

INPUT_SOURCES: tuple[str, ...] = ("headset", "gizmos")
"""Who may send hand frames, in default priority order (see module docstring)."""


@dataclasses.dataclass(frozen=True)
class SimLoopConfig:
    hand_timeout_s: float = 0.25
    """Hand data older than this is ignored: a silent client freezes the targets (the robot holds)."""
    source_release_s: float = 2.0
    """An input source keeps control until it has sent nothing for this long [s]: a headset's short tracking
    or frame gaps hold the robot instead of handing it to the debug view's gizmos."""
    placement: WorldPlacement = WorldPlacement()
    timing_window: int = 3600
    """Tick durations kept for `tick_times_ms` (one minute at 60 Hz)."""
    realtime_priority: int | None = None
    """Run the sim thread under SCHED_FIFO at this priority (1-99; Linux, needs CAP_SYS_NICE). The thread
    sleeps most of each tick, so this costs others little and keeps ticks on time on a busy machine (were
    ticks to overrun, it would hold one core; the other stays free). None (default) leaves the scheduler
    alone; `spd collect` and the benchmark use 10."""


@dataclasses.dataclass(frozen=True)
class SceneAssets:
    """What a newly connected client needs for the current scene (immutable; swapped on reset)."""

    scene_gen: int
    info: SceneInfo
    """With `can_drive=True`; the server rewrites it per connection."""
    meshes: tuple[bytes, ...]
    """Encoded TEXTURE messages (`info.textures` of them), then the MESH messages in `info.bodies` order."""
    body_ids: np.ndarray
    """(n,) body ids in POSES order."""


@dataclasses.dataclass(frozen=True)
class TickOutput:
    poses: bytes
    cues: tuple[Cue, ...]
    status: Status | None
    """Set when the collection state changed, or once a second."""
    new_scene: bool


class SimLoop:
    """Owns the collection, the retargeter and the physics thread."""

    def __init__(
        self,
        collection: Collection,
        retargeter: Retargeter | None = None,
        config: SimLoopConfig = SimLoopConfig(),
        on_tick: Callable[[TickOutput], None] | None = None,
    ):
        self.collection = collection
        self.config = config
        self.retargeter = (
            retargeter if retargeter is not None else Retargeter(calibrations=collection.calibration.hands)
        )
        """Default: one with the collection's operator calibration (`CollectionConfig.calibration`)."""
        self.on_tick = on_tick
        self.observers: list[Callable[[SimLoop], None]] = []
        """Called on the sim thread after every tick (e.g. the Viser debug view copies poses); keep them short."""
        self._hands: dict[str, tuple[HandsMessage, float]] = {}
        """source -> (latest frame, monotonic arrival time [s])."""
        self._hands_lock = threading.Lock()
        self._preferred_source = INPUT_SOURCES[0]
        self.active_source: str | None = None
        """The input source in control at the last tick (its frame drove, or it holds the robot between frames),
        or None: no source has sent anything within `source_release_s`."""
        self.frames_dropped: collections.Counter[str] = collections.Counter()
        """Fresh frames per source not applied because another source was in control."""
        self._actions: queue.SimpleQueue[tuple[str, concurrent.futures.Future]] = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.tick_count = 0
        self.hand_seq_applied = 0
        self.hand_frames_used = 0
        self.last_command = np.zeros(joints.NUM_JOINTS)
        """(56,) the targets applied at the last tick [rad]."""
        self._clutch_dropped = True
        self.tick_times_ms: collections.deque[float] = collections.deque(maxlen=config.timing_window)
        """Wall time [ms] of each tick's work (sleep excluded)."""
        self.tick_cpu_ms: collections.deque[float] = collections.deque(maxlen=config.timing_window)
        """CPU time [ms] of the sim thread per tick: what the tick costs, without time lost to other processes."""
        self.ticks_late = 0
        self.realtime = False
        """True once the sim thread runs under SCHED_FIFO (`SimLoopConfig.realtime_priority`)."""
        self.last_retarget_ms = 0.0
        self._times_lock = threading.Lock()
        self._scene_gen = 0
        self._last_status_tick = -(10**9)
        self._status_dirty = True
        self._new_scene()

    # ----------------------------------------------------------------------------- thread-safe API

    def submit_hands(self, message: HandsMessage, source: str = "headset") -> None:
        """Latest tracking frame from `source` (one of `INPUT_SOURCES`; any thread)."""
        _check_source(source)
        with self._hands_lock:
            self._hands[source] = (message, time.monotonic())

    def hand_over(self, source: str) -> None:
        """Give `source` control whenever it sends frames (`"gizmos"`: even with a headset driving);
        `"headset"` restores the default. Thread-safe."""
        _check_source(source)
        with self._hands_lock:
            self._preferred_source = source

    def submit_action(self, action: str) -> concurrent.futures.Future[ActionOutcome]:
        """Queue a pedal button or direct action; the future resolves on the sim thread with its `ActionOutcome`.

        Raises `MessageRejected` at once for an unknown action name."""
        pedal.resolve(action, False)  # validates the name
        future: concurrent.futures.Future[ActionOutcome] = concurrent.futures.Future()
        self._actions.put((action, future))
        return future

    @property
    def preferred_source(self) -> str:
        return self._preferred_source

    def _take_hands(self) -> tuple[HandsMessage | None, str | None]:
        """The frame that drives this tick (None: the robot holds) and the source in control: the first of
        the preferred order that sent a frame within `source_release_s` (see module docstring)."""
        now = time.monotonic()
        with self._hands_lock:
            recent = {
                s: (m, now - t)
                for s, (m, t) in self._hands.items()
                if now - t <= self.config.source_release_s
            }
            order = [self._preferred_source] + [s for s in INPUT_SOURCES if s != self._preferred_source]
        source = next((s for s in order if s in recent), None)
        for s, (_, age_s) in recent.items():
            if s != source and age_s <= self.config.hand_timeout_s:
                self.frames_dropped[s] += 1
        if source is None or recent[source][1] > self.config.hand_timeout_s:
            return None, source
        return recent[source][0], source

    def tick_times_snapshot_ms(self, cpu: bool = False) -> np.ndarray:
        """Durations [ms] of the last `timing_window` ticks: wall time of the work (not the sleep), or the
        sim thread's CPU time with `cpu`."""
        with self._times_lock:
            return np.array(self.tick_cpu_ms if cpu else self.tick_times_ms, dtype=np.float64)

    @property
    def assets(self) -> SceneAssets:
        return self._assets

    def start(self) -> None:
        self._thread = threading.Thread(target=self.run, name="spd-vr-sim", daemon=True)
        self._thread.start()

    def stop(self, close_episode: bool = True) -> None:
        """Stop the thread and close the open episode: incomplete, since only the pedal's `done` finishes
        one (an episode cut short by quitting reads like one cut short by a crash, rows up to the stop)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        if close_episode:
            self.collection.close(complete=False)

    # ------------------------------------------------------------------------------------- loop

    def run(self) -> None:
        if self.config.realtime_priority is not None:
            self.realtime = _set_realtime(self.config.realtime_priority)
        next_t = time.monotonic()
        while not self._stop.is_set():
            t0, c0 = time.perf_counter(), time.thread_time()
            out = self.tick()
            with self._times_lock:
                self.tick_times_ms.append(1e3 * (time.perf_counter() - t0))
                self.tick_cpu_ms.append(1e3 * (time.thread_time() - c0))
            if self.on_tick is not None:
                self.on_tick(out)
            next_t += CONTROL_DT_S
            delay = next_t - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                self.ticks_late += 1
                if delay < -CONTROL_DT_S:
                    next_t = time.monotonic()  # far behind: restart the schedule, don't burst

    def tick(self) -> TickOutput:
        """One 60 Hz tick (normally called by `run` on the sim thread)."""
        col = self.collection
        cues: list[Cue] = []
        new_scene = False
        t_ns = time.monotonic_ns()
        while True:
            try:
                action, future = self._actions.get_nowait()
            except queue.Empty:
                break
            gen = col.episode
            try:
                outcome = col.apply(pedal.resolve(action, col.paused), t_ns)
            except Exception as e:  # never let an action kill the loop
                future.set_exception(e)
                continue
            future.set_result(outcome)
            cues.append(Cue(outcome.cue, outcome.text))
            self._status_dirty = True
            if col.episode != gen:
                self._new_scene()
                new_scene = True
                cues.append(Cue("new_task", col.scene.prompt))
            elif outcome.cue == "revert":
                self._restart_retargeter()

        scene = col.scene
        hands, source = self._take_hands()
        if source != self.active_source:
            self._drop_clutch()  # a new source re-anchors the clutch: no jump
            self.active_source = source
        contact = hand_contacts(scene)
        if col.paused:
            self._drop_clutch()  # no jump on resume
        else:
            if hands is None:  # silent or no client: the targets freeze exactly, the robot holds
                self._drop_clutch()
                command = self.last_command
            else:
                self._clutch_dropped = False
                self.hand_seq_applied = hands.seq
                self.hand_frames_used += 1
                inputs = {}
                for side in joints.SIDES:
                    wrist = hands.wrist(side)
                    if wrist is not None:
                        inputs[side] = HandInput(wrist[0], wrist[1], hands.keypoints_m(side))
                t_rt = time.perf_counter()
                command = joints.clip_to_limits(self.retargeter.tick(inputs, clutch_engaged=True).q_rad)
                self.last_retarget_ms = 1e3 * (time.perf_counter() - t_rt)
                self.last_command = command
            col.record(t_ns, command, contact)
            scene.step(command)
        self.tick_count += 1
        flags = (PoseFlags.PAUSED if col.paused else 0) | (PoseFlags.RECORDING if col.writer else 0)
        flags |= (PoseFlags.LEFT_CONTACT if contact[0] else 0) | (
            PoseFlags.RIGHT_CONTACT if contact[1] else 0
        )
        ids = self._assets.body_ids
        poses = PosesMessage.encode_arrays(
            self._scene_gen,
            self.tick_count,
            self.hand_seq_applied,
            float(scene.data.time),
            int(flags),
            scene.data.xpos[ids],
            scene.data.xquat[ids],
        )
        status = None
        if self._status_dirty or self.tick_count - self._last_status_tick >= 60:
            status = self.status(contact)
            self._status_dirty = False
            self._last_status_tick = self.tick_count
        for observer in self.observers:
            observer(self)
        return TickOutput(poses, tuple(cues), status, new_scene)

    def _drop_clutch(self) -> None:
        """Disengage the retargeter's clutches once, so the next tracked frame re-anchors (no jump)."""
        if not self._clutch_dropped:
            self.retargeter.tick({}, clutch_engaged=False)
            self._clutch_dropped = True

    def _restart_retargeter(self) -> None:
        """Retarget from the scene's current targets (after a reset or a revert); the robot holds."""
        self.last_command = self.collection.scene.data.ctrl[: joints.NUM_JOINTS].copy()
        self.retargeter.reset(self.last_command)
        self._clutch_dropped = True

    def status(self, contact: tuple[bool, bool] | None = None) -> Status:
        col = self.collection
        contact = hand_contacts(col.scene) if contact is None else contact
        return Status(
            paused=col.paused,
            episode=col.episode,
            ticks=col.ticks,
            elapsed_s=round(col.ticks / 60.0, 2),
            checkpoints=len(col.checkpoints) - 1,
            contact=contact,
            saved=col.saved,
        )

    def _new_scene(self) -> None:
        """After a reset: restart the retargeter from the new scene's robot state, rebuild the assets."""
        col = self.collection
        scene = col.scene
        self._scene_gen += 1
        self._restart_retargeter()
        meshes = body_meshes(scene.model)
        textures = mesh_textures(scene.model, meshes)
        p = self.config.placement
        info = SceneInfo(
            scene_gen=self._scene_gen,
            scene=scene.name,
            task=col.sample.task,
            prompt=scene.prompt,
            target_duration_s=float(scene.task.target_duration_s),
            bodies=[BodyInfo(m.body_id, m.body_name) for m in meshes],
            world_position_xr_m=tuple(float(x) for x in p.origin_xr_m),
            world_quat_xr_xyzw=p.quat_xr_world_xyzw(),
            can_drive=True,
            textures=len(textures),
        )
        encoded = tuple(
            TextureMessage(
                self._scene_gen, t.texture_id, TextureKind.CUBE if t.cube else TextureKind.TWO_D, t.rgba
            ).encode()
            for t in textures.values()
        ) + tuple(
            MeshMessage(
                self._scene_gen,
                m.body_id,
                m.vertices_m,
                m.faces,
                tuple(MeshPart(q.n_faces, q.texture_id, tuple(int(c) for c in q.rgba)) for q in m.parts),
                m.uv,
            ).encode()
            for m in meshes
        )
        self._assets = SceneAssets(
            self._scene_gen, info, encoded, np.array([m.body_id for m in meshes], dtype=np.int64)
        )


def _check_source(source: str) -> None:
    if source not in INPUT_SOURCES:
        raise InvalidConfigError(f"unknown input source {source!r}; valid: {', '.join(INPUT_SOURCES)}")


def _set_realtime(priority: int) -> bool:
    """SCHED_FIFO for the calling thread (Linux: pid 0 = this thread); False where not permitted."""
    import os
    import warnings

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        return True
    except (AttributeError, PermissionError, OSError) as e:
        warnings.warn(
            f"spd-vr: could not give the sim thread real-time priority ({e}); running without", stacklevel=2
        )
        return False
