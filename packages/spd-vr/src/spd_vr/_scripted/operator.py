"""The scripted operator: performs tasks in sim through the same path a human takes.

A human in VR gives, per hand and per 60 Hz tick, a tracked wrist pose (WebXR frame, x-y-z-w) and the 25
XRHand keypoints, plus the pedal (clutch); spd-retarget's `Retargeter` turns them into the 56-D command that
drives the simulated robot, and the episode is recorded through spd-data's `SimEpisodeWriter`. The scripted
operator produces exactly those inputs:

    operator script (per task)  ->  wrist pose in world + hand shape (palm-frame keypoints), per side
      -> WebXR frame: p_xr = R_world_webxr^T p_world, R_xr = R_world_webxr^T R_world   (clutch engaged at
         the robot's home wrist pose, so the clutch's relative mapping reproduces the world target)
      -> `Retargeter.tick({side: HandInput(p, quat_xyzw, keypoints)}, clutch_engaged=True)` -> command (56,)
      -> the scored, recorded trial (`spd_vr._trial.run_trial`: SimEpisodeWriter row, `scene.step`, rubric)

Like a human watching the scene, a script reads object poses from the sim and corrects its hand by what it
sees (`servo`: the wrist target integrates the error of a point on the robot hand). Scripts are generators
that yield once per tick; `Operator.move` interpolates a minimum-jerk path there.

Task scripts live in `spd_vr._scripted.SCRIPTS` (a literal registry): task name -> script. Per-episode randomization comes
from the task registry (`spd_sim._tasks.reset_task(task, seed)`: object placements, sizes, masses, friction)
plus the operator's own choices drawn from the same seed (which block, which hand, speeds).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Generator, Iterator
from pathlib import Path

import mujoco
import numpy as np

from spd_retarget import (
    R_WORLD_WEBXR,
    HandInput,
    Retargeter,
    pose_keypoints_palm,
    wxyz_from_mat,
    wxyz_to_xyzw,
)
from spd_sim import FINGERTIP_SITES, WRIST_SITES, SceneConfig, joints
from spd_sim.rates import CONTROL_HZ
from spd_vr._trial import TrialResult, run_trial

SIDES = joints.SIDES
FINGER_ROWS = {
    "thumb": slice(1, 5),
    "index": slice(5, 10),
    "middle": slice(10, 15),
    "ring": slice(15, 20),
    "pinky": slice(20, 25),
}
"""Rows of the 25 XRHand keypoints per digit (row 0 is the wrist)."""


def hand_shape(side: str, **closure: float) -> np.ndarray:
    """Palm-frame keypoints (25, 3) [m]: each digit blended from flat (0) to fist (1).

    `hand_shape("right", index=0, thumb=1)` is a pointing hand; digits not named take `rest` (default 0).
    """
    flat = pose_keypoints_palm("flat", side)
    fist = pose_keypoints_palm("fist", side)
    rest = closure.pop("rest", 0.0)
    out = flat.copy()
    for digit, rows in FINGER_ROWS.items():
        a = float(closure.get(digit, rest))
        out[rows] = (1 - a) * flat[rows] + a * fist[rows]
    return out


def min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s)


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_axis(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1 - np.cos(angle_rad)) * K @ K


def interp_rot(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    """Geodesic interpolation R0 -> R1 at fraction s."""
    dR = R1 @ R0.T
    angle = np.arccos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0))
    axis = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    if np.linalg.norm(axis) < 1e-9:  # no rotation (or exactly 180 degrees, which scripts never ask for)
        return R1.copy() if s >= 1.0 else R0.copy()
    return rot_axis(axis, s * angle) @ R0


@dataclasses.dataclass
class HandTarget:
    """One side's operator state: where the robot hand's `point` should be, its orientation and shape."""

    p_world_m: np.ndarray
    """(3,) world position of the servoed point (the wrist site, or `point_in_wrist_m` on the hand)."""
    R_world: np.ndarray
    """(3, 3) orientation of the wrist site frame (x volar, z along the fingers)."""
    shape: np.ndarray
    """(25, 3) palm-frame keypoints."""
    point_in_wrist_m: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    """The servoed point in the wrist site frame (zeros: the wrist itself; e.g. a fingertip's offset)."""


class Operator:
    """Per-tick state of the scripted operator: targets per side, servo corrections, the scene it watches."""

    SERVO_GAIN = 0.015
    """Fraction of the seen position error added to the wrist command per tick (a slow visual servo)."""
    SERVO_LIMIT_M = 0.06

    def __init__(self, scene, rng: np.random.Generator):
        self.scene = scene
        self.rng = rng
        m = scene.model
        self._wrist_site = {s: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, WRIST_SITES[s]) for s in SIDES}
        self._tip_site = {
            s: [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, n) for n in FINGERTIP_SITES[s]] for s in SIDES
        }
        self.home: dict[str, HandTarget] = {}
        for s in SIDES:
            p, R = self.wrist_pose(s)
            self.home[s] = HandTarget(p, R, hand_shape(s, rest=0.1))
        self.target = {s: dataclasses.replace(self.home[s]) for s in SIDES}
        self.correction = {s: np.zeros(3) for s in SIDES}
        self.servo = {s: False for s in SIDES}
        self.tick = 0

    # --- what the operator sees
    def wrist_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """(p (3,), R (3, 3)) of the robot's wrist site in the world now."""
        d, i = self.scene.data, self._wrist_site[side]
        return d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy()

    def fingertip(self, side: str, finger: str) -> np.ndarray:
        return self.scene.data.site_xpos[self._tip_site[side][joints.FINGERS.index(finger)]].copy()

    def point_offset(self, side: str, point_world_m: np.ndarray) -> np.ndarray:
        """A world point on the robot hand in its wrist frame (to servo that point)."""
        p, R = self.wrist_pose(side)
        return R.T @ (np.asarray(point_world_m) - p)

    def body_pose(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        i = mujoco.mj_name2id(self.scene.model, mujoco.mjtObj.mjOBJ_BODY, body)
        return self.scene.data.xpos[i].copy(), self.scene.data.xmat[i].reshape(3, 3).copy()

    # --- what the operator does (generators: one yield per 60 Hz tick)
    def wait(self, duration_s: float) -> Iterator[None]:
        for _ in range(max(1, round(duration_s * CONTROL_HZ))):
            yield

    def move(
        self,
        side: str,
        duration_s: float,
        p_world_m: np.ndarray | None = None,
        R_world: np.ndarray | None = None,
        shape: np.ndarray | None = None,
    ) -> Iterator[None]:
        """Minimum-jerk move of `side`'s servoed point / orientation / hand shape over `duration_s`."""
        yield from self.move_both({side: (p_world_m, R_world, shape)}, duration_s)

    def move_both(self, goals: dict[str, tuple], duration_s: float) -> Iterator[None]:
        start = {s: dataclasses.replace(self.target[s]) for s in goals}
        n = max(1, round(duration_s * CONTROL_HZ))
        for k in range(1, n + 1):
            a = min_jerk(k / n)
            for s, (p, R, shape) in goals.items():
                t0, t = start[s], self.target[s]
                if p is not None:
                    t.p_world_m = (1 - a) * t0.p_world_m + a * np.asarray(p, float)
                if R is not None:
                    t.R_world = interp_rot(t0.R_world, R, a)
                if shape is not None:
                    t.shape = (1 - a) * t0.shape + a * shape
            yield

    def set_point(self, side: str, point_in_wrist_m: np.ndarray) -> None:
        """Servo `point_in_wrist_m` (wrist frame) from now on; the target keeps that point where it is."""
        t = self.target[side]
        p, R = self.wrist_pose(side)
        t.point_in_wrist_m = np.asarray(point_in_wrist_m, float)
        t.p_world_m = p + R @ t.point_in_wrist_m

    # --- inputs to the retargeter
    def wrist_command(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """World wrist pose the operator's hand is at: target point minus its offset, plus the servo term."""
        t = self.target[side]
        p_wrist = t.p_world_m - t.R_world @ t.point_in_wrist_m
        if self.servo[side]:
            p_now, R_now = self.wrist_pose(side)
            seen = p_now + R_now @ t.point_in_wrist_m
            c = self.correction[side] + self.SERVO_GAIN * (t.p_world_m - seen)
            norm = np.linalg.norm(c)
            self.correction[side] = c if norm < self.SERVO_LIMIT_M else c * (self.SERVO_LIMIT_M / norm)
        return p_wrist + self.correction[side], t.R_world

    def hand_inputs(self) -> dict[str, HandInput]:
        """This tick's tracking sample in WebXR coordinates, as a headset would report it."""
        out = {}
        R_wx = R_WORLD_WEBXR
        for s in SIDES:
            p_world, R_world = self.wrist_command(s)
            p_xr = R_wx.T @ p_world
            R_xr = R_wx.T @ R_world
            keypoints_xr = self.target[s].shape @ R_xr.T + p_xr
            out[s] = HandInput(p_xr, wxyz_to_xyzw(wxyz_from_mat(R_xr)), keypoints_xr)
        return out


Script = Callable[[Operator], Generator[None, None, None]]


def run_scripted_episode(
    task: str,
    seed: int,
    out_dir: str | Path | None = None,
    *,
    script: Script | None = None,
    max_duration_s: float | None = None,
    on_tick: Callable[[Operator, np.ndarray], None] | None = None,
    keep_failed: bool = True,
    scene_config: SceneConfig = SceneConfig(),
) -> TrialResult:
    """The scored, recorded trial (`spd_vr._trial`) with the scripted operator as its source: reset `task`
    from `seed`, run its script through the retargeter for at most `max_duration_s` [s] (default: the task's
    target duration), record to `out_dir/<task>_seed<seed>.h5`, score with the rubric.

    With `keep_failed=False` the episode file of an unsuccessful attempt is removed (a human operator would
    discard it too); the result still reports it. `on_tick(operator, command)` after each tick.
    `scene_config` builds the scene (e.g. `SceneConfig(domain=TargetDomain())`: the target domain).
    """
    from spd_vr._scripted import script_for

    script = script or script_for(task)
    op: Operator | None = None

    def start(scene):
        nonlocal op
        op = Operator(scene, np.random.default_rng([seed, 7919]))
        retargeter = Retargeter(q_init_rad=scene.qpos_robot)
        gen = script(op)

        def command_for(tick: int):
            op.tick = tick
            try:
                next(gen)
            except StopIteration:
                return None
            return retargeter.tick(op.hand_inputs(), clutch_engaged=True).q_rad

        return command_for

    def after_tick(tick: int, command: np.ndarray) -> None:
        op.tick = tick + 1
        if on_tick is not None:
            on_tick(op, command)

    def max_ticks(scene) -> int:
        return round((max_duration_s or scene.task.target_duration_s) * CONTROL_HZ)

    path = None if out_dir is None else Path(out_dir) / f"{task}_seed{seed:04d}.h5"
    result = run_trial(
        task,
        seed,
        start=start,
        max_ticks=max_ticks,
        operator="spd_vr._scripted",
        record_path=path,
        on_tick=after_tick,
        scene_config=scene_config,
    )
    if path is not None and not keep_failed and not result.success:
        path.unlink()
        result = dataclasses.replace(result, path=None)
    return result
