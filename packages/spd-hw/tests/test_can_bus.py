import pytest

from spd_hw._can_bus import CanBusConfig, bus_load, check_bus_bandwidth, open_bus
from spd_hw._errors import CanBusError


def test_six_motors_at_250_hz_use_about_40_percent_of_a_1_mbit_bus():
    assert bus_load(6, 250, 1_000_000) == pytest.approx(0.405)
    assert check_bus_bandwidth(6, 250, 1_000_000) == pytest.approx(0.405)


def test_an_overloaded_bus_is_refused_with_the_numbers():
    with pytest.raises(CanBusError, match="limit is 70%"):
        check_bus_bandwidth(12, 500, 1_000_000)


def test_an_unopenable_bus_gives_a_clear_error():
    with pytest.raises(CanBusError, match="cannot open CAN bus"):
        open_bus(CanBusConfig(interface="socketcan", channel="spd-no-such-can"))


def test_virtual_bus_opens():
    bus = open_bus(CanBusConfig(interface="virtual", channel="spd-test-open"))
    bus.shutdown()
