"""Station checks: CAN links from iproute2, motor traffic heard by listening, cameras and headset lines."""

from __future__ import annotations

import json

import can
import pytest

from spd_hw import _dm_motor as dm_motor
from spd_hw._arm_model import arm_model
from spd_hw._dm_driver import DmArmDriver
from spd_hw._emulator import DmMotorEmulator, EmulatorConfig
from spd_hw._station_check import (
    STATUSES,
    CanLink,
    CheckResult,
    check_can,
    check_motor_traffic,
    parse_adb_devices,
    parse_ip_links,
    station_checks,
)

# `ip -details -json link` of a station with one USB-CAN adapter (down) and a vcan (up), trimmed.
IP_LINKS = [
    {"ifindex": 1, "ifname": "lo", "operstate": "UNKNOWN", "link_type": "loopback"},
    {"ifindex": 2, "ifname": "eth0", "operstate": "UP", "link_type": "ether"},
    {"ifindex": 3, "ifname": "can0", "operstate": "DOWN", "link_type": "can", "linkinfo": {"info_kind": "can"}},
    {"ifindex": 4, "ifname": "vcan0", "operstate": "UNKNOWN", "link_type": "can", "linkinfo": {"info_kind": "vcan"}},
]  # fmt: skip


def test_ip_links_keep_only_can_interfaces_with_their_state():
    links, n = parse_ip_links(json.dumps(IP_LINKS))
    assert n == 4
    assert links == [CanLink("can0", "can", "DOWN"), CanLink("vcan0", "vcan", "UNKNOWN")]
    assert [x.up for x in links] == [False, True]
    with pytest.raises(ValueError, match="unreadable"):
        parse_ip_links("not json")


def test_a_down_interface_warns_and_says_how_to_bring_it_up():
    checks = check_can(0.05, links=[CanLink("spd-test-down", "can", "DOWN")])
    assert [c.name for c in checks] == ["can interfaces"]  # no listening on a link that is down
    assert checks[0].status == "warn" and "ip link set <if> up" in checks[0].fix
    assert check_can(0.05, links=[])[0].status == "info"


def test_motor_traffic_lists_the_ids_heard_while_a_driver_servos_the_emulated_arm():
    channel = "spd-test-station-traffic"
    emu = DmMotorEmulator(
        can.Bus(interface="virtual", channel=channel),
        dm_motor.YAM_PRO_MOTORS,
        arm_model("left"),
        EmulatorConfig(),
    ).start()
    drv = DmArmDriver(can.Bus(interface="virtual", channel=channel), dm_motor.YAM_PRO_MOTORS)
    try:
        drv.enable()  # the servo thread now commands every motor each cycle; the emulator replies
        result = check_motor_traffic(channel, listen_s=0.3, interface="virtual")
    finally:
        drv.close()
        emu.stop()
        drv.bus.shutdown(), emu.bus.shutdown()
    assert result.status == "ok", result
    for m in dm_motor.YAM_PRO_MOTORS:
        assert str(m.reply_id) in result.detail


def test_a_quiet_bus_is_information_not_an_error():
    result = check_motor_traffic("spd-test-station-quiet", listen_s=0.1, interface="virtual")
    assert result.status == "info" and "no frames" in result.detail


def test_adb_device_lines_split_into_ready_and_unauthorized():
    text = (
        "List of devices attached\n* daemon started successfully\n2G0YC1ZF8B0123\tdevice\nXYZ\tunauthorized\n"
    )
    assert parse_adb_devices(text) == (["2G0YC1ZF8B0123"], ["XYZ"], 2)
    assert parse_adb_devices("List of devices attached\n") == ([], [], 0)


def test_station_checks_on_this_machine_report_every_area_and_never_fail():
    checks = station_checks(can_listen_s=0.05)
    names = [c.name for c in checks]
    for area in ("can interfaces", "cameras", "headset (adb)"):
        assert area in names
    assert all(isinstance(c, CheckResult) and c.status in STATUSES for c in checks)
    assert not any(c.essential or c.status == "fail" for c in checks)
    with pytest.raises(ValueError, match="valid: ok, warn, fail, info"):
        CheckResult("x", "fine", "")  # type: ignore[arg-type]
