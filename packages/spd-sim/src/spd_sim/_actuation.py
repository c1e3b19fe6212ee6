"""How a scene's 56-D joint command becomes actuator inputs: the `Actuation` protocol.

    scene, _ = reset_task("mugs_hang_mug", seed=0, config=SceneConfig(actuation=my_factory))
    scene.step(command_rad)        # the actuation turns the command into data.ctrl, at its own rate

`SceneConfig.actuation` None (the default) keeps the model's ideal position servos: `Scene.step` writes the
56 targets (clipped into the joint limits) into `data.ctrl[:56]` and runs its 8 physics steps at 480 Hz,
bit for bit as before. Set, it is a factory `scene -> Actuation`, called once on the compiled scene, and the
scene changes in two ways (both applied to the spec before compiling, so model and spec agree):
    arms    the 12 arm actuators (`joints.ARM_JOINTS` of both sides) are direct torque inputs: ctrl = joint
            torque [Nm] (gain 1, no bias, ctrl unlimited; the joint's actuator force range stays, the
            actuation must respect its own motor limits).
    weight  gravity compensation is off on every robot body (the hands' bodies had it on, standing in for
            the arm follower's gravity feed-forward): the arms carry the links' and the hands' weight, as
            the real arms do, and the actuation must hold it.
The 44 hand actuators stay position servos (the real Sharpa Wave hand is position-controlled by its vendor
firmware): the actuation writes their targets.

Per `Scene.step(command_rad)` with an actuation:
    actuation.set_command(clip_to_limits(command_rad))   (skipped when the command is None: the last holds)
    substeps x: actuation.apply(scene); mj_step            apply writes data.ctrl[:56] for the next 480 Hz step
so an actuation runs anything slower than 480 Hz (a 120 Hz follower, a 250 Hz servo) by counting the
`apply` calls since its last `reset`. `Scene.reset()` and `Scene.set_state()` call `actuation.reset(scene)`:
it re-anchors on the scene's current state (the measured pose), as a real controller does at start-up.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import mujoco
import numpy as np

from spd_sim import joints

if TYPE_CHECKING:
    from spd_sim._scene import Scene


@runtime_checkable
class Actuation(Protocol):
    """Turns the 56-D joint command [rad] into the scene's actuator inputs, at its own rate (see module)."""

    def reset(self, scene: Scene) -> None:
        """Start over from the scene's current state (after `Scene.reset` / `Scene.set_state`): hold the
        measured pose until the next command, and write `scene.data.ctrl[:56]` for it."""

    def set_command(self, command_rad: np.ndarray) -> None:
        """The latest joint targets (56,) [rad], canonical order, already clipped into the joint limits."""

    def apply(self, scene: Scene) -> None:
        """Write `scene.data.ctrl[:56]` for the next 480 Hz physics step: arm entries are joint torques
        [Nm], hand entries position targets [rad]."""


ActuationFactory = Callable[["Scene"], Actuation]
"""`SceneConfig.actuation`: builds the scene's actuation once, on the compiled scene."""

SERVO_ACTUATION = "servo"
"""`actuation_name(None)`: the model's ideal position servos (`SceneConfig.actuation` None)."""


def actuation_name(factory: ActuationFactory | None) -> str:
    """The name a record gives `SceneConfig.actuation`: "servo" for None, else the factory's `__name__`
    (a class such as spd-hw's `FollowerActuation`, or a function), else its type's name (a `partial`,
    a callable object). Sim episodes log it (`spd_data.SimEpisode.actuation`)."""
    if factory is None:
        return SERVO_ACTUATION
    return getattr(factory, "__name__", None) or type(factory).__name__


def arm_actuator_names() -> list[str]:
    """The 12 arm actuators (= joints) that an actuation drives with torque, canonical order."""
    return [f"{side}_{j}" for side in joints.SIDES for j in joints.ARM_JOINTS]


def arm_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """(12,) actuator ids of the arm joints (left J1..J6, right J1..J6)."""
    return np.array(
        [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in arm_actuator_names()], np.int64
    )


def torque_driven_arms(spec: mujoco.MjSpec) -> None:
    """Make `spec`'s arm actuators direct torque inputs and turn gravity compensation off on the robot
    (in place; the scene does this before compiling when `SceneConfig.actuation` is set)."""
    for name in arm_actuator_names():
        act = spec.actuator(name)
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.gainprm = [1.0] + [0.0] * 9
        act.biastype = mujoco.mjtBias.mjBIAS_NONE
        act.biasprm = [0.0] * 10
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for side in joints.SIDES:
        root = spec.body(f"{side}_arm")
        for body in (root, *root.find_all(mujoco.mjtObj.mjOBJ_BODY)):
            body.gravcomp = 0.0


__all__ = [
    "SERVO_ACTUATION",
    "Actuation",
    "ActuationFactory",
    "actuation_name",
    "arm_actuator_ids",
    "arm_actuator_names",
    "torque_driven_arms",
]
