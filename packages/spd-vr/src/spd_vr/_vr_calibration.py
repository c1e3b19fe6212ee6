"""`spd calibrate` in VR: the guided finger-calibration routine fed by the WebXR hands the headset streams.

    result = calibrate_in_vr("ana", ServerConfig(port=8765), on_prompt=print)   # open the printed URL
    if result.accepted: save_operator_calibration("ana", result.hands, "webxr")

The headset connects to the same sim server as `spd collect` (scene, robot, token, TLS); its HANDS frames
reach the retargeter as every tick's `HandInput`s, and a `CalibrationTap` (a `Retargeter` that also feeds
each tick's keypoints to spd-retarget's `CalibrationRoutine`, timed by the sim thread's monotonic clock)
records them while the robot's hands follow with the nominal map, so the operator sees the hands respond.
Each prompt ("Pose 3 of 7: Pinch thumb and index fingertips together, both hands") is printed through
`on_prompt` and shown in the headset as a head-locked cue, repeated every `PROMPT_REPEAT_S` while the pose
lasts. Nothing is recorded and no episode is written.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Mapping

from spd_retarget import (
    CalibrationResult,
    CalibrationRoutine,
    CalibrationRoutineConfig,
    HandInput,
    Retargeter,
    RetargeterConfig,
)
from spd_vr._collection_session import Collection, CollectionConfig
from spd_vr._errors import SpdVrError
from spd_vr._messages import Cue
from spd_vr._server import ServerConfig, SimServer
from spd_vr._sim_loop import SimLoop, SimLoopConfig, TickOutput

PROMPT_REPEAT_S = 2.0
"""A prompt is shown again this often [s] (a headset cue stays up for 2.5 s)."""
PROMPT_CUE_KIND = "new_task"
"""The headset shows a pose prompt like a new task's prompt (a green head-locked panel)."""


class CalibrationTimeout(SpdVrError, TimeoutError):
    """The routine did not finish in time (no headset, or hands not tracked); names the pose reached."""


class CalibrationTap(Retargeter):
    """A `Retargeter` that also feeds every tick's tracked keypoints to a `CalibrationRoutine`.

    `tick` runs on the sim thread; `on_prompt(text)` is called there when the routine's prompt changes and
    `finished` is set when the routine is done."""

    def __init__(
        self,
        routine: CalibrationRoutine,
        on_prompt: Callable[[str], None] = lambda text: None,
        config: RetargeterConfig = RetargeterConfig(),
        clock_s: Callable[[], float] = time.monotonic,
    ):
        super().__init__(config)
        self.routine = routine
        self.on_prompt = on_prompt
        self.clock_s = clock_s
        self.finished = threading.Event()

    def tick(self, inputs: Mapping[str, HandInput | None], clutch_engaged: bool | Mapping[str, bool]):
        if inputs and not self.routine.done:
            keypoints = {side: (None if i is None else i.keypoints_m) for side, i in inputs.items()}
            new = self.routine.add_frame(self.clock_s(), keypoints)
            if new is not None:
                self.on_prompt(new)
            if self.routine.done:
                self.finished.set()
        return super().tick(inputs, clutch_engaged)


def calibrate_in_vr(
    operator: str,
    server_config: ServerConfig = ServerConfig(),
    routine_config: CalibrationRoutineConfig = CalibrationRoutineConfig(),
    *,
    scene: str = "jenga",
    timeout_s: float | None = None,
    on_prompt: Callable[[str], None] = print,
    on_ready: Callable[[SimServer], None] | None = None,
) -> CalibrationResult:
    """Serve the page, run the routine on the headset's hands, stop the server, return the fit.

    `on_ready(server)` runs once the server is up (print its URL, start an emulated headset);
    `timeout_s` bounds the wait (`CalibrationTimeout` naming the pose reached when it runs out)."""
    routine = CalibrationRoutine(operator, "webxr", routine_config)
    prompt_lock = threading.Lock()
    shown = {"text": routine.prompt, "at": -float("inf")}

    def prompt(text: str) -> None:
        with prompt_lock:
            shown["text"], shown["at"] = text, -float("inf")
        on_prompt(text)

    tap = CalibrationTap(routine, prompt)
    collection = Collection(CollectionConfig(scene=scene, operator=operator, out_dir=None))
    sim = SimLoop(collection, retargeter=tap, config=SimLoopConfig())
    server = SimServer(sim, server_config)
    server.start(start_sim=False)
    broadcast = sim.on_tick

    def on_tick(out: TickOutput) -> None:
        now = time.monotonic()
        with prompt_lock:
            due = now - shown["at"] >= PROMPT_REPEAT_S
            if due:
                shown["at"] = now
            text = shown["text"]
        if due:
            out = dataclasses.replace(out, cues=(*out.cues, Cue(PROMPT_CUE_KIND, text)))
        broadcast(out)

    sim.on_tick = on_tick
    sim.start()
    try:
        on_prompt(routine.prompt)
        if on_ready is not None:
            on_ready(server)
        if not tap.finished.wait(timeout=timeout_s):
            raise CalibrationTimeout(
                f"calibration timed out after {timeout_s} s at pose {routine.pose!r}; is the headset "
                "connected with the session token, and are both hands tracked?"
            )
    finally:
        server.stop()
    return routine.fit()
