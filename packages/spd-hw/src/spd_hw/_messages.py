"""Every message on the SPD hardware graph, as a dataclass with its topic, field shapes and dtypes.

A message class lists its array fields in `SCHEMA` as name -> (dtype, shape); a shape entry of -1 means
"any length" (JPEG bytes). `to_fields()` gives the arrays for `wire.encode`; `from_message()` checks a
decoded `wire.Message` against the schema (reason `schema` on mismatch) and returns the dataclass.

Topics (publisher process in brackets):
    command                 JointCommand  [leader]        56-D joint targets at 60 Hz
    operator                OperatorFrame [operator input] wrist poses + 25 keypoints per hand (+ optional
                                                          56-D joint targets from a replayed stream)
    wrist_pose              WristPoses    [webxr]         Quest controller wrist poses at 60 Hz
    glove                   GloveFrame    [glove]         Manus keypoints
    pedal                   PedalState    [pedal]         three buttons
    {side}_arm              ArmState      [arm follower]  120 Hz observation of one arm
    {side}_hand             HandState     [hand follower] 120 Hz observation of one hand
    cam_{camera}            CameraFrame   [camera]        one JPEG at 30 fps
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from spd_hw._errors import MalformedMessage, UnknownNameError
from spd_hw._wire import Message

NUM_KEYPOINTS = 25
"""Manus glove keypoints per hand."""


class Safety:
    """`ArmState.safety` codes."""

    ACTIVE = 0
    """Tracking leader commands."""
    WAITING = 1
    """Torque on, holding the measured pose, no command received yet (or after a reset)."""
    DAMPED = 2
    """A fault: damped hold with gravity compensation (kp = 0, kd = damping)."""
    OFF = 3
    """A fault: motors disabled (torque off)."""
    NAMES: ClassVar[dict[int, str]] = {0: "active", 1: "waiting", 2: "damped", 3: "off"}


@dataclasses.dataclass
class _Base:
    TOPIC: ClassVar[str] = ""
    SCHEMA: ClassVar[dict[str, tuple[str, tuple[int, ...]]]] = {}
    FINITE: ClassVar[tuple[str, ...]] = ()
    """Fields that must hold only finite numbers (reason `non_finite` otherwise)."""

    def to_fields(self) -> dict[str, np.ndarray]:
        out = {}
        for name, (dt, _shape) in self.SCHEMA.items():
            value = getattr(self, name)
            if value is not None:
                out[name] = np.asarray(value, dtype=dt)
        return out

    @classmethod
    def from_message(cls, msg: Message):
        kwargs = {}
        for name, (dt, shape) in cls.SCHEMA.items():
            if name not in msg.fields:
                if name in getattr(cls, "OPTIONAL", ()):
                    kwargs[name] = None
                    continue
                raise MalformedMessage("schema", f"{msg.topic}: missing field {name!r}")
            a = msg.fields[name]
            if a.dtype != np.dtype(dt):
                raise MalformedMessage("schema", f"{msg.topic}.{name}: dtype {a.dtype}, expected {dt}")
            if len(a.shape) != len(shape) or any(s not in (-1, n) for s, n in zip(shape, a.shape)):
                raise MalformedMessage("schema", f"{msg.topic}.{name}: shape {a.shape}, expected {shape}")
            if name in cls.FINITE and not np.all(np.isfinite(a)):
                raise MalformedMessage(
                    "non_finite",
                    f"{msg.topic}.{name}: NaN or inf at {np.flatnonzero(~np.isfinite(a))[:8].tolist()}",
                )
            kwargs[name] = a
        return cls(**kwargs)


@dataclasses.dataclass
class JointCommand(_Base):
    """56-D joint position targets [rad] in `spd_sim.joints` order."""

    TOPIC: ClassVar[str] = "command"
    SCHEMA: ClassVar = {"q_rad": ("<f8", (56,))}
    FINITE: ClassVar = ("q_rad",)
    q_rad: np.ndarray


@dataclasses.dataclass
class OperatorFrame(_Base):
    """What the operator does, one 60 Hz sample, in the tracking frame (WebXR reference space: y up, -z
    forward, metres; quaternions x-y-z-w as WebXR gives them), left then right.

    `wrist_pos_m (2, 3)`, `wrist_xyzw (2, 4)`, `keypoints_m (2, 25, 3)` (NaN where not tracked),
    `clutch ()` (the pedal's clutch button). `q_target_rad (56,)` is optional: a replayed stream may carry
    joint targets directly; the leader then publishes them as they are (see `spd_hw._leader`).
    """

    TOPIC: ClassVar[str] = "operator"
    SCHEMA: ClassVar = {
        "wrist_pos_m": ("<f8", (2, 3)),
        "wrist_xyzw": ("<f8", (2, 4)),
        "keypoints_m": ("<f8", (2, NUM_KEYPOINTS, 3)),
        "clutch": ("|b1", ()),
        "q_target_rad": ("<f8", (56,)),
    }
    OPTIONAL: ClassVar = ("q_target_rad",)
    FINITE: ClassVar = ("q_target_rad",)
    wrist_pos_m: np.ndarray
    wrist_xyzw: np.ndarray
    keypoints_m: np.ndarray
    clutch: np.ndarray
    q_target_rad: np.ndarray | None = None


@dataclasses.dataclass
class WristPoses(_Base):
    """Quest controller wrist poses from WebXR, tracking frame, x-y-z-w; `valid (2,)` per side."""

    TOPIC: ClassVar[str] = "wrist_pose"
    SCHEMA: ClassVar = {"wrist_pos_m": ("<f8", (2, 3)), "wrist_xyzw": ("<f8", (2, 4)), "valid": ("|b1", (2,))}
    wrist_pos_m: np.ndarray
    wrist_xyzw: np.ndarray
    valid: np.ndarray


@dataclasses.dataclass
class GloveFrame(_Base):
    """Manus glove keypoints (2, 25, 3) [m], left then right, in the glove's wrist frame."""

    TOPIC: ClassVar[str] = "glove"
    SCHEMA: ClassVar = {"keypoints_m": ("<f8", (2, NUM_KEYPOINTS, 3))}
    keypoints_m: np.ndarray


@dataclasses.dataclass
class PedalState(_Base):
    """Foot pedal buttons (record, clutch, reset), 1 = pressed."""

    TOPIC: ClassVar[str] = "pedal"
    SCHEMA: ClassVar = {"buttons": ("|u1", (3,))}
    BUTTONS: ClassVar[tuple[str, ...]] = ("record", "clutch", "reset")
    buttons: np.ndarray

    def pressed(self, button: str) -> bool:
        """Whether `button` (one of `BUTTONS`) is held down."""
        if button not in self.BUTTONS:
            raise UnknownNameError("pedal button", button, self.BUTTONS)
        return bool(self.buttons[self.BUTTONS.index(button)])


@dataclasses.dataclass
class ArmState(_Base):
    """One arm's observation at 120 Hz: joint positions [rad], velocities [rad/s], torques [Nm] (6,),
    DM state codes and temperatures [degC] (6,), the follower's commanded target `q_target_rad (6,)`,
    `safety` (a `Safety` code), `fault` (a `spd_hw._watchdog.FAULT_CODES` value) and `command_t_ns`, the
    header time of the last leader command applied (0 = none yet)."""

    SCHEMA: ClassVar = {
        "q_rad": ("<f8", (6,)),
        "dq_rad_s": ("<f8", (6,)),
        "tau_nm": ("<f8", (6,)),
        "q_target_rad": ("<f8", (6,)),
        "motor_state": ("|u1", (6,)),
        "temp_mosfet_c": ("<f4", (6,)),
        "temp_rotor_c": ("<f4", (6,)),
        "safety": ("|u1", ()),
        "fault": ("|u1", ()),
        "command_t_ns": ("<i8", ()),
    }
    q_rad: np.ndarray
    dq_rad_s: np.ndarray
    tau_nm: np.ndarray
    q_target_rad: np.ndarray
    motor_state: np.ndarray
    temp_mosfet_c: np.ndarray
    temp_rotor_c: np.ndarray
    safety: np.ndarray
    fault: np.ndarray
    command_t_ns: np.ndarray

    @staticmethod
    def topic(side: str) -> str:
        return f"{side}_arm"


@dataclasses.dataclass
class HandState(_Base):
    """One hand's observation at 120 Hz: joint positions and targets [rad] (22,)."""

    SCHEMA: ClassVar = {"q_rad": ("<f8", (22,)), "q_target_rad": ("<f8", (22,))}
    q_rad: np.ndarray
    q_target_rad: np.ndarray

    @staticmethod
    def topic(side: str) -> str:
        return f"{side}_hand"


@dataclasses.dataclass
class CameraFrame(_Base):
    """One JPEG frame: `jpeg (n,) uint8`, `capture_t_ns ()` (monotonic time of exposure/render)."""

    SCHEMA: ClassVar = {"jpeg": ("|u1", (-1,)), "capture_t_ns": ("<i8", ())}
    jpeg: np.ndarray
    capture_t_ns: np.ndarray

    @staticmethod
    def topic(camera: str) -> str:
        return f"cam_{camera}"


@dataclasses.dataclass
class SimFault(_Base):
    """Fault injection into a sim arm (its emulator): `kind` a `SIM_FAULT_KINDS` code, `joint` (0..5),
    `active` on/off. Only arm processes in sim mode with a `sim_control` publisher listen."""

    SCHEMA: ClassVar = {"kind": ("|u1", ()), "joint": ("|u1", ()), "active": ("|b1", ())}
    KINDS: ClassVar[dict[str, int]] = {"drop_feedback": 1, "motor_error": 2, "garbage_frames": 3}
    kind: np.ndarray
    joint: np.ndarray
    active: np.ndarray

    @staticmethod
    def topic(side: str) -> str:
        return f"sim_fault_{side}"

    @classmethod
    def make(cls, kind: str, active: bool = True, joint: int = 0) -> SimFault:
        return cls(np.uint8(cls.KINDS[kind]), np.uint8(joint), np.bool_(active))


__all__ = [
    "NUM_KEYPOINTS",
    "ArmState",
    "CameraFrame",
    "GloveFrame",
    "HandState",
    "JointCommand",
    "OperatorFrame",
    "PedalState",
    "Safety",
    "SimFault",
    "WristPoses",
]
