"""The Damiao (DM) motor CAN protocol (MIT mode), as public DM drivers implement it, and the motor table.

Frames are classic CAN, 11-bit ids, 8 data bytes, 1 Mbit/s.

MIT command, arbitration id = motor id; each float mapped linearly onto [lo, hi] and clamped, big-endian
nibble packing:
    d0-d1 position (16 bit)   d2 vel[11:4]   d3 vel[3:0]<<4 | kp[11:8]   d4 kp[7:0]
    d5 kd[11:4]               d6 kd[3:0]<<4 | tau[11:8]                  d7 tau[7:0]
    position +-P_MAX rad, velocity +-V_MAX rad/s, torque +-T_MAX Nm (per motor model, `MOTOR_MODELS`),
    kp 0..500 Nm/rad, kd 0..5 Nm s/rad. The motor applies tau = kp (p - q) + kd (v - dq) + tau_ff.
Special frames on the motor id: 0xFF x 7 then FC enable, FD disable, FE save zero, FB clear error.
Reply on motor id + 0x10:
    d0 state<<4 | (motor id & 0xF)   d1-d2 position (16)   d3 vel[11:4]   d4 vel[3:0]<<4 | tau[11:8]
    d5 tau[7:0]   d6 MOSFET temperature [degC]   d7 rotor temperature [degC]
Positions on the wire wrap within +-P_MAX; `MultiTurnUnwrapper` turns them into continuous angles.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Sequence

import numpy as np

from spd_hw._errors import lookup

KP_MAX = 500.0
"""kp range [0, KP_MAX] Nm/rad, all DM models."""
KD_MAX = 5.0
"""kd range [0, KD_MAX] Nm s/rad, all DM models."""
REPLY_ID_OFFSET = 0x10


@dataclasses.dataclass(frozen=True)
class MotorLimits:
    """The MIT mapping ranges of one motor model; must equal the motor's PMAX/VMAX/TMAX registers."""

    p_max_rad: float
    v_max_rad_s: float
    t_max_nm: float


MOTOR_MODELS: dict[str, MotorLimits] = {
    "DM4340": MotorLimits(p_max_rad=12.5, v_max_rad_s=10.0, t_max_nm=28.0),
    "DM4310": MotorLimits(p_max_rad=12.5, v_max_rad_s=30.0, t_max_nm=10.0),
}
"""Motor model -> mapping ranges (data; add a model by adding a line)."""


def motor_limits(model: str) -> MotorLimits:
    return lookup(MOTOR_MODELS, "DM motor model", model)


@dataclasses.dataclass(frozen=True)
class MotorSpec:
    """One motor of an arm: joint name (side-local), CAN id, model, and calibration.

    joint angle [rad] = direction * (motor position - zero_offset_rad).
    """

    joint: str
    can_id: int
    model: str
    direction: float = 1.0
    zero_offset_rad: float = 0.0

    @property
    def limits(self) -> MotorLimits:
        return motor_limits(self.model)

    @property
    def reply_id(self) -> int:
        return self.can_id + REPLY_ID_OFFSET


YAM_PRO_MOTORS: tuple[MotorSpec, ...] = (
    MotorSpec("joint1", 0x01, "DM4340"),
    MotorSpec("joint2", 0x02, "DM4340"),
    MotorSpec("joint3", 0x03, "DM4340"),
    MotorSpec("joint4", 0x04, "DM4340"),  # YAM Pro: 40:1 on J4 (stock YAM: DM4310), as in spd-sim
    MotorSpec("joint5", 0x05, "DM4310"),
    MotorSpec("joint6", 0x06, "DM4310"),
)
"""The YAM Pro arm's motor map, base to flange (one CAN bus per arm)."""


class MotorStatus(enum.IntEnum):
    """The reply's state nibble."""

    DISABLED = 0x0
    OK = 0x1
    OVER_VOLTAGE = 0x8
    UNDER_VOLTAGE = 0x9
    OVER_CURRENT = 0xA
    MOSFET_OVER_TEMPERATURE = 0xB
    ROTOR_OVER_TEMPERATURE = 0xC
    LOST_COMMUNICATION = 0xD
    OVERLOAD = 0xE

    @property
    def is_error(self) -> bool:
        return self >= 0x8


_SPECIAL_PREFIX = b"\xff" * 7
ENABLE = _SPECIAL_PREFIX + b"\xfc"
DISABLE = _SPECIAL_PREFIX + b"\xfd"
SAVE_ZERO = _SPECIAL_PREFIX + b"\xfe"
CLEAR_ERROR = _SPECIAL_PREFIX + b"\xfb"
SPECIAL_FRAMES: dict[bytes, str] = {
    ENABLE: "enable",
    DISABLE: "disable",
    SAVE_ZERO: "save_zero",
    CLEAR_ERROR: "clear_error",
}


def mit_torque_nm(p_rad, v_rad_s, kp, kd, tau_ff_nm, q_rad, dq_rad_s, t_max_nm):
    """The torque [Nm] a motor in MIT mode applies at (q, dq): kp (p - q) + kd (v - dq) + tau_ff, clamped to
    +-T_MAX (motor space; floats or equal-shape arrays). The emulator and `FollowerActuation` both use it."""
    tau = kp * (p_rad - q_rad) + kd * (v_rad_s - dq_rad_s) + tau_ff_nm
    return np.clip(tau, -t_max_nm, t_max_nm)


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """Clamp `x` onto [lo, hi] and map it linearly onto 0 .. 2**bits - 1 (truncating, as DM's C code)."""
    x = min(max(x, lo), hi)
    return int((x - lo) * ((1 << bits) - 1) / (hi - lo))


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    return u * (hi - lo) / ((1 << bits) - 1) + lo


class WireRoundTrip:
    """What n motors' MIT commands and replies carry through their frames, for all motors at once.

    `command(cmd)` = `unpack_mit(pack_mit(*cmd[i], limits[i]), limits[i])` per row of an (n, 5) array
    (p_rad, v_rad_s, kp, kd, tau_nm), `reply(p, v)` = the position and velocity of
    `unpack_reply(pack_reply(...))`: each field clamped to its range and truncated onto its bits, with the
    same arithmetic as `float_to_uint` / `uint_to_float` (the tests pin it bitwise to them). For
    `FollowerActuation`, which round-trips 12 motors every servo cycle inside the physics loop."""

    def __init__(self, limits: Sequence[MotorLimits]):
        p = np.array([lim.p_max_rad for lim in limits])
        v = np.array([lim.v_max_rad_s for lim in limits])
        t = np.array([lim.t_max_nm for lim in limits])
        zero = np.zeros_like(p)
        self._cmd_lo = np.stack([-p, -v, zero, zero, -t], axis=1)
        self._cmd_hi = np.stack([p, v, zero + KP_MAX, zero + KD_MAX, t], axis=1)
        self._cmd_scale = np.array([(1 << b) - 1 for b in (16, 12, 12, 12, 12)], np.float64)
        self._rep_lo = np.stack([-p, -v], axis=1)
        self._rep_hi = np.stack([p, v], axis=1)
        self._rep_scale = np.array([(1 << 16) - 1, (1 << 12) - 1], np.float64)

    @staticmethod
    def _through(x, lo, hi, scale):
        u = np.floor((np.clip(x, lo, hi) - lo) * scale / (hi - lo))
        return u * (hi - lo) / scale + lo

    def command(self, cmd: np.ndarray) -> np.ndarray:
        """(n, 5) MIT commands (motor space) -> what each motor decodes."""
        return self._through(cmd, self._cmd_lo, self._cmd_hi, self._cmd_scale)

    def reply(self, p_rad: np.ndarray, v_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n,) positions and velocities (motor space) -> what the driver decodes from the replies."""
        out = self._through(np.stack([p_rad, v_rad_s], axis=1), self._rep_lo, self._rep_hi, self._rep_scale)
        return out[:, 0], out[:, 1]


def pack_mit(p_rad: float, v_rad_s: float, kp: float, kd: float, tau_nm: float, limits: MotorLimits) -> bytes:
    """The 8 data bytes of an MIT-mode command."""
    p = float_to_uint(p_rad, -limits.p_max_rad, limits.p_max_rad, 16)
    v = float_to_uint(v_rad_s, -limits.v_max_rad_s, limits.v_max_rad_s, 12)
    kp_u = float_to_uint(kp, 0.0, KP_MAX, 12)
    kd_u = float_to_uint(kd, 0.0, KD_MAX, 12)
    t = float_to_uint(tau_nm, -limits.t_max_nm, limits.t_max_nm, 12)
    return bytes(
        [
            p >> 8,
            p & 0xFF,
            v >> 4,
            ((v & 0xF) << 4) | (kp_u >> 8),
            kp_u & 0xFF,
            kd_u >> 4,
            ((kd_u & 0xF) << 4) | (t >> 8),
            t & 0xFF,
        ]
    )


def unpack_mit(data: bytes, limits: MotorLimits) -> tuple[float, float, float, float, float]:
    """Inverse of `pack_mit` (what the firmware reads): (p_rad, v_rad_s, kp, kd, tau_nm)."""
    p = (data[0] << 8) | data[1]
    v = (data[2] << 4) | (data[3] >> 4)
    kp = ((data[3] & 0xF) << 8) | data[4]
    kd = (data[5] << 4) | (data[6] >> 4)
    t = ((data[6] & 0xF) << 8) | data[7]
    return (
        uint_to_float(p, -limits.p_max_rad, limits.p_max_rad, 16),
        uint_to_float(v, -limits.v_max_rad_s, limits.v_max_rad_s, 12),
        uint_to_float(kp, 0.0, KP_MAX, 12),
        uint_to_float(kd, 0.0, KD_MAX, 12),
        uint_to_float(t, -limits.t_max_nm, limits.t_max_nm, 12),
    )


@dataclasses.dataclass(frozen=True)
class MotorReply:
    """A decoded reply frame (position wrapped within +-P_MAX)."""

    status: int
    id_nibble: int
    p_rad: float
    v_rad_s: float
    tau_nm: float
    temp_mosfet_c: int
    temp_rotor_c: int


def pack_reply(
    can_id: int,
    status: int,
    p_rad: float,
    v_rad_s: float,
    tau_nm: float,
    t_mos_c: float,
    t_rotor_c: float,
    limits: MotorLimits,
) -> bytes:
    """The 8 data bytes of a reply (what the firmware sends; used by the emulator)."""
    p = float_to_uint(p_rad, -limits.p_max_rad, limits.p_max_rad, 16)
    v = float_to_uint(v_rad_s, -limits.v_max_rad_s, limits.v_max_rad_s, 12)
    t = float_to_uint(tau_nm, -limits.t_max_nm, limits.t_max_nm, 12)
    clamp8 = lambda x: min(max(round(x), 0), 255)  # noqa: E731
    return bytes(
        [
            ((status & 0xF) << 4) | (can_id & 0xF),
            p >> 8,
            p & 0xFF,
            v >> 4,
            ((v & 0xF) << 4) | (t >> 8),
            t & 0xFF,
            clamp8(t_mos_c),
            clamp8(t_rotor_c),
        ]
    )


def unpack_reply(data: bytes, limits: MotorLimits) -> MotorReply:
    p = (data[1] << 8) | data[2]
    v = (data[3] << 4) | (data[4] >> 4)
    t = ((data[4] & 0xF) << 8) | data[5]
    return MotorReply(
        status=data[0] >> 4,
        id_nibble=data[0] & 0xF,
        p_rad=uint_to_float(p, -limits.p_max_rad, limits.p_max_rad, 16),
        v_rad_s=uint_to_float(v, -limits.v_max_rad_s, limits.v_max_rad_s, 12),
        tau_nm=uint_to_float(t, -limits.t_max_nm, limits.t_max_nm, 12),
        temp_mosfet_c=data[6],
        temp_rotor_c=data[7],
    )


def wrap_position(p_rad: float, p_max_rad: float) -> float:
    """A continuous angle as the motor reports it: wrapped into [-p_max, p_max)."""
    span = 2.0 * p_max_rad
    return (p_rad + p_max_rad) % span - p_max_rad


class MultiTurnUnwrapper:
    """Continuous angle from wrapped readings: a jump larger than P_MAX between readings is a wrap."""

    def __init__(self, p_max_rad: float):
        self.span = 2.0 * p_max_rad
        self.turns = 0
        self.last: float | None = None

    def update(self, p_wrapped_rad: float) -> float:
        if self.last is not None:
            d = p_wrapped_rad - self.last
            if d > self.span / 2:
                self.turns -= 1
            elif d < -self.span / 2:
                self.turns += 1
        self.last = p_wrapped_rad
        return p_wrapped_rad + self.turns * self.span
