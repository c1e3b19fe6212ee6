import os

import numpy as np
import pytest

from spd_hw._errors import BackendUnavailable
from spd_hw._pedal import KeyboardPedal, make_pedal


def test_keyboard_pedal_toggles_record_and_clutch_and_pulses_reset():
    r, w = os.pipe()
    with os.fdopen(r, "rb", buffering=0) as stream:
        pedal = KeyboardPedal(stream)
        os.write(w, b"rc")
        assert list(pedal.read()) == [1, 1, 0]
        os.write(w, b"xr?")
        assert list(pedal.read()) == [0, 1, 1]
        assert list(pedal.read()) == [0, 1, 0]  # reset is momentary
        assert pedal.read().dtype == np.uint8
    os.close(w)


def test_hid_pedal_needs_the_extra():
    try:
        import hid  # noqa: F401
    except ImportError:
        with pytest.raises(BackendUnavailable, match=r"spd-hw\[hid\]"):
            make_pedal("hid", vendor_id=1, product_id=2)
