"""A collection session: task resets from spd-sim's registry, checkpoints, revert, skip, and one episode file
per attempt written through spd-data's `SimEpisodeWriter` as it is collected (on a writer thread:
`spd_vr._threaded_writer`).

Runs on the sim thread only (`spd_vr._sim_loop.SimLoop` calls it between physics steps), so nothing here
locks. The operator's finger calibration (`CollectionConfig.calibration`, spd-retarget's
`OperatorCalibration`; the nominal map when none is given) drives the session's retargeter, and every
episode records which one in its `versions` attribute: `operator_calibration` (operator name),
`operator_calibration_sha256` (of the operator file; "nominal" for the nominal map),
`operator_calibration_version` and `operator_calibration_source`.

Files: `<out_dir>/<episode_id>.h5`; a skipped episode is closed incomplete, with a `skip` event, and
moved to `<out_dir>/skipped/` (never deleted). A killed server leaves the current file readable up to its
last flush (spd-data flushes at least every 0.5 s).
"""

from __future__ import annotations

import dataclasses
import random
import time
from pathlib import Path

import numpy as np

from spd_data import SimEpisodeWriterConfig
from spd_retarget import NOMINAL_OPERATOR, OperatorCalibration, load_operator_calibration
from spd_sim import RobotConfig, Scene, SceneConfig, hand_object_contacts, tasks
from spd_vr._errors import InvalidConfigError
from spd_vr._threaded_writer import ThreadedSimEpisodeWriter


@dataclasses.dataclass(frozen=True)
class CollectionConfig:
    scene: str
    """Scene name (`spd_sim._scenes.registry.scene_names()`)."""
    task: str | None = None
    """One task of that scene, or None: each reset draws one of the scene's tasks at random."""
    operator: str = "anonymous"
    calibration: OperatorCalibration | None = None
    """The operator's finger calibration (`spd_retarget.load_operator_calibration`); None: the nominal map."""
    out_dir: Path | None = Path("episodes")
    """Where episodes go; None records nothing (view / debug sessions)."""
    seed: int | None = None
    """Seed of the session's task and scene draws; None: from the OS."""
    robot_alpha: float = 0.35
    """Alpha of the robot's geoms in the headset (`RobotConfig.translucent_arms`; rendering only)."""
    writer: SimEpisodeWriterConfig = SimEpisodeWriterConfig()


@dataclasses.dataclass(frozen=True)
class ActionOutcome:
    """What a pedal (or direct) action did: `cue` kind (see `spd_vr._messages.CUE_KINDS`) and a line for the operator."""

    cue: str
    text: str
    accepted: bool = True


def hand_contacts(scene: Scene) -> tuple[bool, bool]:
    """(left, right): is that hand touching any scene object now."""
    touching = hand_object_contacts(scene)
    return bool(touching["left"]), bool(touching["right"])


class Collection:
    """The scene being collected and its episode file. All methods run on the sim thread."""

    def __init__(self, config: CollectionConfig):
        if config.task is not None and config.task not in tasks.list_tasks(config.scene):
            raise InvalidConfigError(
                f"task {config.task!r} is not a task of scene {config.scene!r}; "
                f"valid: {', '.join(tasks.list_tasks(config.scene))}"
            )
        if not tasks.list_tasks(config.scene):
            raise InvalidConfigError(f"scene {config.scene!r} has no tasks to collect")
        self.config = config
        self.calibration = config.calibration or load_operator_calibration(NOMINAL_OPERATOR)
        """The calibration the session's retargeter uses, recorded in every episode."""
        self._rng = random.Random(config.seed)
        self.scene_config = SceneConfig(robot=RobotConfig(translucent_arms=config.robot_alpha))
        self.writer: ThreadedSimEpisodeWriter | None = None
        self.scene: Scene
        self.episode = 0
        self.saved = 0
        self.skipped = 0
        self.paused = False
        self.checkpoints: list[np.ndarray] = []
        self.last_path: Path | None = None
        self.reset()

    # ----------------------------------------------------------------------------------- episodes

    def reset(self) -> None:
        """Draw a new task (or the fixed one) and seed, build its scene, open a new episode file."""
        names = [self.config.task] if self.config.task else tasks.list_tasks(self.config.scene)
        task = self._rng.choice(names)
        seed = self._rng.randrange(2**31)
        self.scene, self.sample = tasks.reset_task(task, seed, self.scene_config)
        self.episode += 1
        self.paused = False
        self.checkpoints = [self.scene.get_state()]  # the episode start is always a revert target
        self.episode_start_ns = time.monotonic_ns()
        self.writer = None
        if self.config.out_dir is not None:
            from spd_vr import __version__

            stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())
            episode_id = f"{stamp}_{task}_{_safe(self.config.operator)}_{seed:08x}"
            path = Path(self.config.out_dir) / f"{episode_id}.h5"
            self.writer = ThreadedSimEpisodeWriter(
                path,
                self.scene.model,
                dataclasses.asdict(self.sample),
                robot_qpos_adr=self.scene.qpos_adr,
                episode_id=episode_id,
                versions={"spd_vr": __version__, **self.calibration.provenance()},
                config=self.config.writer,
            )
            self.last_path = path

    @property
    def ticks(self) -> int:
        return 0 if self.writer is None else self.writer.n_ticks

    def record(self, t_ns: int, command_rad: np.ndarray, contact: tuple[bool, bool]) -> None:
        """One row: the state now (before `command_rad` is applied) and the hands' contacts."""
        if self.writer is not None and not self.paused:
            self.writer.append(t_ns, command_rad, self.scene.data, contact)

    def _event(self, kind: str, t_ns: int, detail: dict | None = None) -> None:
        if self.writer is not None:
            self.writer.event(kind, t_ns, detail)

    def close(self, complete: bool = True) -> None:
        if self.writer is not None:
            self.writer.close(complete=complete)
            self.writer = None

    # ------------------------------------------------------------------------------------ actions

    def apply(self, action: str, t_ns: int) -> ActionOutcome:
        """Run one resolved pedal action (`spd_vr._pedal.ACTIONS`)."""
        return getattr(self, f"_do_{action}")(t_ns)

    def _do_checkpoint(self, t_ns: int) -> ActionOutcome:
        left, right = hand_contacts(self.scene)
        if left or right:
            which = "both hands" if left and right else ("left hand" if left else "right hand")
            return ActionOutcome("checkpoint_refused", f"No checkpoint: {which} touching an object", False)
        self.checkpoints.append(self.scene.get_state())
        self._event("checkpoint", t_ns, {"index": len(self.checkpoints) - 1})
        return ActionOutcome("checkpoint", f"Checkpoint {len(self.checkpoints) - 1}")

    def _do_pause(self, t_ns: int) -> ActionOutcome:
        if self.paused:
            return ActionOutcome("paused", "Paused", False)
        self._event("pause", t_ns)
        self.paused = True
        return ActionOutcome("paused", "Paused: pedal 1 = done, 2 = resume, 3 = skip")

    def _do_resume(self, t_ns: int) -> ActionOutcome:
        if not self.paused:
            return ActionOutcome("resumed", "Running", False)
        self.paused = False
        self._event("resume", t_ns)
        return ActionOutcome("resumed", "Resumed")

    def _do_revert(self, t_ns: int) -> ActionOutcome:
        """Restore the last checkpoint exactly (`Scene.set_state`); the next row is a reset row."""
        index = len(self.checkpoints) - 1
        self.scene.set_state(self.checkpoints[-1])
        self._event("revert", t_ns, {"index": index})
        return ActionOutcome(
            "revert", "Reverted to the start" if index == 0 else f"Reverted to checkpoint {index}"
        )

    def _do_skip(self, t_ns: int) -> ActionOutcome:
        """Discard this episode (closed incomplete, moved to skipped/) and reset to a new task."""
        self._event("skip", t_ns)
        path = self.last_path if self.writer is not None else None
        self.close(complete=False)
        if path is not None and path.exists():
            skipped = path.parent / "skipped"
            skipped.mkdir(parents=True, exist_ok=True)
            path.rename(skipped / path.name)
        self.skipped += 1
        self.reset()
        return ActionOutcome("skip", f"Skipped. New task: {self.scene.prompt}")

    def _do_done(self, t_ns: int) -> ActionOutcome:
        """Finish this episode (completion marker written) and reset to a new task."""
        recorded = self.ticks
        self.close(complete=True)
        if recorded:
            self.saved += 1
        self.reset()
        return ActionOutcome("done", f"Saved ({recorded} ticks). New task: {self.scene.prompt}")


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in name)[:32] or "anonymous"
