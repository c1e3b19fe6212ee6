import os
import time

import pytest

# MuJoCo reads MUJOCO_GL at its first import: set the headless default before any test imports it.
os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture
def wait_until():
    """`wait_until(pred, timeout_s)`: poll `pred` every 50 ms; True as soon as it holds, False at the timeout."""

    def wait(pred, timeout_s: float = 30.0) -> bool:
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            if pred():
                return True
            time.sleep(0.05)
        return False

    return wait
