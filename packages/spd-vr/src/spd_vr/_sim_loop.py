"""The physics thread: MuJoCo at 480 Hz in real time, with a 60 Hz control / stream / record tick.

Each tick (every 1/60 s on an absolute schedule; a late tick is not caught up):
    1. run queued pedal actions (`spd_vr._pedal`) against the `Collection`
    2. the tick's plan (`_plan`): take the latest `HandsMessage` of the source in control (older than
       `hand_timeout_s`: none -> the robot holds; see "Input sources" below) and retarget it with
       spd-retarget (wrists, clutch engaged while running, + fingers -> the 56 position targets)
    3. record the row (state before the command, hand contacts) through spd-data's writer (a writer thread)
    4. `Scene.step`: 8 physics steps (MuJoCo releases the GIL inside mj_step, so the other threads run)
    5. encode POSES and hand it, with any cues, to `on_tick` (the server broadcasts on its own thread)

Threads (`run`, `SimLoopConfig.retarget_thread`, on by default): step 2 runs on its own thread
(`spd_vr._retarget_thread`) `retarget_lead_s` before the tick that applies it, so the sim thread's tick is
the physics and little else; `tick()` called directly (tests, offline tools) plans inline, in order. A plan
made before a reset or a revert is dropped (the robot holds for that tick). A plan that raises (a bug in
retargeting: inputs are validated before) holds the robot and is counted in `retarget_errors`; the loop
goes on. Garbage collection: each scene's objects are frozen out of the cyclic collector once built
(`freeze_gc`): a full collection of the ~110k objects of a server process takes ~75 ms, which on any
thread stalls the tick that needs the GIL then.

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
import gc
import logging
import queue
import sys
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
from spd_vr._retarget_thread import RetargetThread

_log = logging.getLogger(__name__)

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
    alone; `spd collect` and the benchmark use 10. The retarget thread gets the same priority."""
    retarget_thread: bool = True
    """`run` retargets on its own thread ahead of each tick (see module docstring); False: inside the tick, on
    the sim thread, as `tick()` called directly always does."""
    retarget_lead_s: float = 0.004
    """The retarget thread starts a tick's plan this long before the tick starts [s]: about twice a
    retargeting step (~2 ms median, p99 ~4 ms on the loaded 2-core dev machine), so the plan is usually
    ready when the tick starts (else the tick waits for it, up to `retarget_wait_s`); a frame arriving in
    this window waits for the next tick, so a longer lead adds hand-to-pose latency."""
    retarget_wait_s: float = 0.008
    """A tick waits this long for a plan still being computed, then holds the robot [s]."""
    freeze_gc: bool = True
    """While `run` runs, after building each scene: one full garbage collection, then `gc.freeze()` (see
    module docstring); `gc.unfreeze()` when it ends."""
    gil_switch_interval_s: float | None = 0.001
    """`sys.setswitchinterval` while `run` runs (None: leave Python's 5 ms): how long the sim thread can wait
    for the GIL when it comes back from `mj_step` while another thread (I/O, writer) runs Python."""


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


@dataclasses.dataclass(frozen=True)
class _Plan:
    """What a tick applies (made by `SimLoop._plan`, inline or on the retarget thread)."""

    command: np.ndarray | None
    """(56,) targets [rad], or None: hold the last targets (paused, no fresh frame, retargeting failed)."""
    hand_seq: int
    retarget_ms: float
    gen: int
    """`SimLoop._retarget_gen` when it was made: a reset or revert since makes it stale."""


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
        self.retarget_errors = 0
        """Plans whose retargeting raised (the robot held; logged)."""
        self.plans_dropped = 0
        """Plans made before a reset or revert and not applied."""
        self._retarget_lock = threading.Lock()
        """Held while the retargeter runs or is reset (the retarget thread and the sim thread share it)."""
        self._retarget_gen = 0
        self._retarget_thread: RetargetThread[_Plan] | None = None
        self._running = False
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

    @property
    def retarget_thread(self) -> RetargetThread | None:
        """The running retarget thread (its `late`, `plan_ms`, `plan_cpu_ms`), or None."""
        return self._retarget_thread

    def run(self) -> None:
        cfg = self.config
        if cfg.realtime_priority is not None:
            self.realtime = _set_realtime(cfg.realtime_priority)
        switch_interval = sys.getswitchinterval()
        if cfg.gil_switch_interval_s is not None:
            sys.setswitchinterval(cfg.gil_switch_interval_s)
        next_t = time.monotonic()
        if cfg.retarget_thread:
            self._retarget_thread = RetargetThread(
                self._plan, cfg.retarget_lead_s, cfg.retarget_wait_s, cfg.realtime_priority
            )
            self._retarget_thread.request(next_t)
        self._running = True
        self._freeze_gc()
        try:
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
                if delay < -CONTROL_DT_S:
                    next_t = time.monotonic()  # far behind: restart the schedule, don't burst
                if self._retarget_thread is not None:
                    self._retarget_thread.request(next_t)
                if delay > 0:
                    self._stop.wait(delay)
                else:
                    self.ticks_late += 1
        finally:
            self._running = False
            if self._retarget_thread is not None:
                self._retarget_thread.stop()
            if cfg.freeze_gc:
                gc.unfreeze()
            sys.setswitchinterval(switch_interval)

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
        plan = self._next_plan()
        contact = hand_contacts(scene)
        if not col.paused:
            command = self.last_command  # no plan / hold: the targets freeze exactly, the robot holds
            if plan is not None and plan.command is not None:
                command = self.last_command = plan.command
                self.hand_seq_applied = plan.hand_seq
                self.hand_frames_used += 1
                self.last_retarget_ms = plan.retarget_ms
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

    def _next_plan(self) -> _Plan | None:
        """This tick's plan: made now (no retarget thread), or the retarget thread's (None if it is late or
        was made before a reset / revert)."""
        if self._retarget_thread is None:
            return self._plan()
        _, plan = self._retarget_thread.take()
        if plan is not None and plan.gen != self._retarget_gen:
            self.plans_dropped += 1
            return None
        return plan

    def _plan(self) -> _Plan:
        """Steps 2-3 of a tick (see module docstring): the input source in control, its frame, the retarget.
        Runs on the retarget thread (or inline); touches only the retargeter and the input bookkeeping."""
        with self._retarget_lock:
            gen = self._retarget_gen
            hands, source = self._take_hands()
            if source != self.active_source:
                self._drop_clutch()  # a new source re-anchors the clutch: no jump
                self.active_source = source
            if self.collection.paused or hands is None:  # no jump on resume; silent client: hold
                self._drop_clutch()
                return _Plan(None, 0, 0.0, gen)
            self._clutch_dropped = False
            inputs = {}
            for side in joints.SIDES:
                wrist = hands.wrist(side)
                if wrist is not None:
                    inputs[side] = HandInput(wrist[0], wrist[1], hands.keypoints_m(side))
            t_rt = time.perf_counter()
            try:
                command = joints.clip_to_limits(self.retargeter.tick(inputs, clutch_engaged=True).q_rad)
            except Exception:  # never let one frame stop the loop: hold, re-anchor on the next frame
                self.retarget_errors += 1
                _log.exception("retargeting raised; the robot holds")
                self._drop_clutch()
                return _Plan(None, 0, 0.0, gen)
            return _Plan(command, hands.seq, 1e3 * (time.perf_counter() - t_rt), gen)

    def _drop_clutch(self) -> None:
        """Disengage the retargeter's clutches once, so the next tracked frame re-anchors (no jump)."""
        if not self._clutch_dropped:
            self.retargeter.tick({}, clutch_engaged=False)
            self._clutch_dropped = True

    def _restart_retargeter(self) -> None:
        """Retarget from the scene's current targets (after a reset or a revert); the robot holds. A plan
        made before this is stale (`_Plan.gen`)."""
        with self._retarget_lock:
            self._retarget_gen += 1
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
        if self._running:
            self._freeze_gc()

    def _freeze_gc(self) -> None:
        """One full collection, then everything alive now leaves the cyclic collector (`freeze_gc`)."""
        if self.config.freeze_gc:
            gc.unfreeze()  # the last scene's objects may be garbage now
            gc.collect()
            gc.freeze()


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
