"""The three-button foot pedal (record, clutch, reset): HID backend and a keyboard fallback, and its process.

Backends (`PEDAL_BACKENDS`), each `read() -> (3,) uint8` (1 = pressed):
    hid       a USB HID pedal via hidapi (optional extra `spd-hw[hid]`): `vendor_id`, `product_id`; report
              byte `report_byte` carries the buttons as bits 0, 1, 2.
    keyboard  the controlling terminal: `r` toggles record, `c` toggles clutch, `x` presses reset (a terminal
              has no key-up events, so record and clutch latch).
The pedal process publishes `pedal` (`PedalState`) at 60 Hz; the recorder starts/stops an episode on a
rising edge of record, the leader reads clutch, the arms reset on a rising edge of reset.
"""

from __future__ import annotations

import importlib
import os
import select
import sys
from typing import ClassVar

import numpy as np

from spd_hw._errors import BackendUnavailable, SpdHwError, lookup
from spd_hw._launcher import GraphConfig
from spd_hw._messages import PedalState
from spd_hw._node import Node
from spd_hw._node_settings import PedalSettings


class HidPedal:
    def __init__(self, vendor_id: int, product_id: int, report_byte: int = 0):
        try:
            hid = importlib.import_module("hid")
        except ImportError as e:
            raise BackendUnavailable(
                "pedal backend 'hid' needs hidapi: install the extra `spd-hw[hid]`, or use backend 'keyboard'"
            ) from e
        self.dev = hid.device()
        try:
            self.dev.open(vendor_id, product_id)
        except OSError as e:
            raise SpdHwError(f"cannot open HID pedal {vendor_id:04x}:{product_id:04x}: {e}") from e
        self.dev.set_nonblocking(True)
        self.report_byte = report_byte
        self.buttons = np.zeros(3, np.uint8)

    def read(self) -> np.ndarray:
        report = self.dev.read(64)
        while report:
            bits = report[self.report_byte]
            self.buttons = np.array([(bits >> i) & 1 for i in range(3)], np.uint8)
            report = self.dev.read(64)
        return self.buttons.copy()

    def close(self) -> None:
        self.dev.close()


class KeyboardPedal:
    KEYS: ClassVar[dict[str, int]] = {"r": 0, "c": 1, "x": 2}

    def __init__(self, stream=None):
        self.stream = stream or sys.stdin
        self.fd = self.stream.fileno()
        self.buttons = np.zeros(3, np.uint8)
        self._saved = None
        if os.isatty(self.fd):
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)

    def read(self) -> np.ndarray:
        self.buttons[2] = 0  # reset is momentary
        while select.select([self.fd], [], [], 0)[0]:
            ch = os.read(self.fd, 1).decode(errors="ignore").lower()
            if not ch:
                break
            i = self.KEYS.get(ch)
            if i is None:
                continue
            self.buttons[i] = 1 if i == 2 else 1 - self.buttons[i]
        return self.buttons.copy()

    def close(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)


PEDAL_BACKENDS = {"hid": HidPedal, "keyboard": KeyboardPedal}


def make_pedal(backend: str, **kwargs):
    return lookup(PEDAL_BACKENDS, "pedal backend", backend)(**kwargs)


def run_pedal_node(name: str, settings: PedalSettings, graph: GraphConfig) -> int:
    node = Node.for_process(name, graph.run_dir)
    pedal = make_pedal(settings.backend, **settings.backend_args)
    try:
        node.spin(settings.rate_hz, lambda: node.publish_msg(PedalState(pedal.read())))
    finally:
        pedal.close()
        node.close()
    return 0
