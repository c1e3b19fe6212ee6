import os
import time

import numpy as np
import pytest

# MuJoCo reads MUJOCO_GL at its first import: set the headless default before any test imports it.
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def wait_until():
    """`wait_until(pred, timeout_s)`: poll `pred` every 50 ms; True as soon as it holds, False at the timeout."""

    def wait(pred, timeout_s: float = 120.0) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if pred():
                return True
            time.sleep(0.05)
        return False

    return wait


@pytest.fixture
def safe_transition():
    """`safe_transition(arm, fault)`: (index of the first DAMPED, of the first OFF sample) of a recorded arm
    stream (dict of arrays); asserts both happened and that the first DAMPED sample carries `fault`."""
    from spd_hw._messages import Safety
    from spd_hw._watchdog import FAULT_CODES

    def first(arm: dict, fault: str) -> tuple[int, int]:
        damped = np.flatnonzero(arm["safety"] == Safety.DAMPED)
        off = np.flatnonzero(arm["safety"] == Safety.OFF)
        assert len(damped) and len(off), "the arm never went damped, then off"
        assert arm["fault"][damped[0]] == FAULT_CODES[fault]
        return int(damped[0]), int(off[0])

    return first
