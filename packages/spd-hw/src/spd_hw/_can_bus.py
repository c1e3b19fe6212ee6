"""Opening a CAN bus through python-can, and the bus-bandwidth budget of a servo loop.

Bandwidth: a classic CAN data frame with an 11-bit id and 8 data bytes is 111 bits, up to 135 with
worst-case bit stuffing (`FRAME_BITS_WORST`). The DM servo loop sends one MIT command per motor per cycle
and each motor replies once: 6 motors at 250 Hz is 3000 frames/s = 405 kbit/s worst case, 40.5 % of a
1 Mbit/s bus. `check_bus_bandwidth` refuses configurations above `max_load` (default 70 %: headroom for
retransmissions and special frames).
"""

from __future__ import annotations

import dataclasses

import can

from spd_hw._errors import CanBusError

FRAME_BITS_WORST = 135
"""Worst-case bits of a standard-id, 8-byte classic CAN frame incl. stuffing and interframe space."""


@dataclasses.dataclass(frozen=True)
class CanBusConfig:
    """python-can bus. `interface="virtual"` is in-process (sim); hardware uses e.g. socketcan `can0`."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000
    max_load: float = 0.7


def bus_load(n_motors: int, servo_hz: float, bitrate: int, frames_per_motor: int = 2) -> float:
    """Worst-case fraction of the bus used by `n_motors` each sending and receiving one frame per cycle."""
    return n_motors * frames_per_motor * servo_hz * FRAME_BITS_WORST / bitrate


def check_bus_bandwidth(n_motors: int, servo_hz: float, bitrate: int, max_load: float = 0.7) -> float:
    """Return the worst-case load; raise `CanBusError` if it exceeds `max_load`."""
    load = bus_load(n_motors, servo_hz, bitrate)
    if load > max_load:
        raise CanBusError(
            f"{n_motors} motors at {servo_hz:g} Hz need {load:.0%} of a {bitrate / 1e6:g} Mbit/s bus "
            f"(worst case, {FRAME_BITS_WORST} bits/frame); the limit is {max_load:.0%}: lower the servo rate "
            f"or split the motors over more buses"
        )
    return load


def open_bus(config: CanBusConfig) -> can.BusABC:
    """Open the bus; a clear `CanBusError` if python-can cannot."""
    try:
        if config.interface == "virtual":
            return can.Bus(interface="virtual", channel=config.channel, receive_own_messages=False)
        return can.Bus(interface=config.interface, channel=config.channel, bitrate=config.bitrate)
    except (can.CanError, OSError, ValueError, ImportError) as e:
        raise CanBusError(f"cannot open CAN bus {config.interface}:{config.channel}: {e}") from e
