"""Station checks of a robot or collection station: CAN links, motor traffic, cameras, the headset.

    for c in station_checks(can_listen_s=0.3):
        print(c.status, c.name, c.detail, c.fix)

Each check returns typed `CheckResult`s (status ok / warn / fail / info, what was found, what to do) and
never raises for a missing device: on a dev box without a robot every check reports "info". Nothing here
sends: on a CAN interface the motor check only listens (DM motors reply only when commanded, so a quiet
idle bus is not an error). `spd doctor` prints these after its software checks.
"""

from __future__ import annotations

import dataclasses
import glob
import json
import shutil
import subprocess
import time
from collections.abc import Iterable
from typing import Literal

Status = Literal["ok", "warn", "fail", "info"]
STATUSES: tuple[Status, ...] = ("ok", "warn", "fail", "info")


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """One check: `status` ok (works), warn (present but not usable), fail (broken), info (absent, fine
    off a station); `fix` says what to do when it is not ok."""

    name: str
    status: Status
    detail: str
    fix: str = ""
    essential: bool = False
    """Needed by every SPD job on this machine (station checks never are)."""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(
                f"check {self.name!r}: unknown status {self.status!r}; valid: {', '.join(STATUSES)}"
            )


@dataclasses.dataclass(frozen=True)
class CanLink:
    """A CAN network interface from `ip -details -json link`."""

    name: str
    kind: str
    """"can" (a real adapter) or "vcan"."""
    state: str
    """Operational state: UP, DOWN, UNKNOWN (vcan links report UNKNOWN when up)."""

    @property
    def up(self) -> bool:
        return self.state in ("UP", "UNKNOWN")


def run_command(cmd: list[str], timeout_s: float = 10.0, env: dict | None = None) -> tuple[int, str]:
    """(exit code, stdout + stderr) of `cmd`; 127 when the program is missing, 124 when it timed out."""
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env)
        return p.returncode, (p.stdout + p.stderr).strip()
    except FileNotFoundError:
        return 127, f"{cmd[0]}: not found"
    except subprocess.TimeoutExpired:
        return 124, f"{' '.join(cmd)}: timed out after {timeout_s:.0f} s"


def parse_ip_links(ip_json: str) -> tuple[list[CanLink], int]:
    """(CAN links, number of links) of `ip -details -json link` output; ValueError if it is not JSON."""
    try:
        links = json.loads(ip_json)
    except json.JSONDecodeError as e:
        raise ValueError(f"ip -json output unreadable: {e}") from e
    out = []
    for link in links:
        kind = (link.get("linkinfo") or {}).get("info_kind") or ""
        if link.get("link_type") == "can" or kind in ("can", "vcan"):
            out.append(CanLink(link["ifname"], kind or "can", link.get("operstate", "?")))
    return out, len(links)


def can_interfaces() -> tuple[list[CanLink], str]:
    """CAN links of this machine (iproute2's `ip`), and how they were found."""
    ip = shutil.which("ip")
    if ip is None:
        return [], "`ip` not found (iproute2)"
    rc, text = run_command([ip, "-details", "-json", "link"])
    if rc != 0:
        return [], f"ip link failed: {text[:120]}"
    try:
        links, n = parse_ip_links(text)
    except ValueError as e:
        return [], str(e)
    return links, f"{n} links"


def listen_ids(bus, listen_s: float) -> set[int]:
    """Arbitration ids of the frames a python-can `bus` receives in `listen_s` [s] (receive only)."""
    ids: set[int] = set()
    end = time.monotonic() + listen_s
    while (left := end - time.monotonic()) > 0:
        msg = bus.recv(timeout=min(0.05, left))
        if msg is not None:
            ids.add(msg.arbitration_id)
    return ids


def check_motor_traffic(channel: str, listen_s: float = 0.3, interface: str = "socketcan") -> CheckResult:
    """Listen on one CAN channel for `listen_s` [s]: ok with the ids heard, info on a quiet bus."""
    name = f"motor traffic on {channel}"
    try:
        import can

        with can.Bus(interface=interface, channel=channel, receive_own_messages=False) as bus:
            ids = listen_ids(bus, listen_s)
    except Exception as e:  # python-can missing, interface gone, no permission: reported, never fatal
        return CheckResult(name, "warn", f"{type(e).__name__}: {e}")
    if ids:
        return CheckResult(name, "ok", f"{len(ids)} CAN ids heard in {listen_s:.1f} s: {sorted(ids)[:16]}")
    return CheckResult(
        name,
        "info",
        f"no frames in {listen_s:.1f} s (DM motors reply only when commanded)",
        "run `spd teleop` with the arms powered to see motor replies",
    )


def check_can(listen_s: float = 0.3, links: Iterable[CanLink] | None = None) -> list[CheckResult]:
    """The CAN interfaces (found with `ip`, or `links`), then motor traffic on each one that is up."""
    how = "given"
    if links is None:
        links, how = can_interfaces()
    links = list(links)
    try:
        import can

        configs = can.detect_available_configs(interfaces=["socketcan"])
        detected = f"; python-can socketcan: {[c.get('channel') for c in configs]}"
    except Exception as e:  # python-can missing or no socketcan support on this OS
        detected = f"; python-can detect: {type(e).__name__}"
    if not links:
        return [
            CheckResult(
                "can interfaces",
                "info",
                f"none ({how}){detected}",
                "on a robot station: plug in the USB-CAN adapters and "
                "`ip link set can0 up type can bitrate 1000000`",
            )
        ]
    checks = [
        CheckResult(
            "can interfaces",
            "ok" if all(x.up for x in links) else "warn",
            ", ".join(f"{x.name} ({x.kind}, {x.state})" for x in links) + detected,
            "bring the interface up: `ip link set <if> up type can bitrate 1000000`"
            if any(not x.up for x in links)
            else "",
        )
    ]
    checks += [check_motor_traffic(x.name, listen_s) for x in links if x.up]
    return checks


def check_cameras() -> CheckResult:
    """Video devices (/dev/video*) and RealSense cameras (the optional pyrealsense2 SDK)."""
    devices = sorted(glob.glob("/dev/video*"))
    n = 0
    try:
        import pyrealsense2 as rs  # optional vendor SDK (spd-hw[realsense])

        n = len(rs.context().query_devices())
        rs_detail = f"pyrealsense2 {getattr(rs, '__version__', '?')}: {n} RealSense device(s)"
    except ImportError:
        rs_detail = "pyrealsense2 not installed"
    except Exception as e:
        rs_detail = f"pyrealsense2 error: {e}"
    status: Status = "ok" if (devices or n) else "info"
    return CheckResult(
        "cameras",
        status,
        f"{len(devices)} video device(s) {devices[:6]}; {rs_detail}",
        ""
        if status == "ok"
        else "on a robot station: connect the three D405s (and install spd-hw[realsense])",
    )


def parse_adb_devices(text: str) -> tuple[list[str], list[str], int]:
    """(ready serials, unauthorized serials, devices listed) of `adb devices` output."""
    lines = [ln for ln in text.splitlines()[1:] if ln.strip() and not ln.startswith("*")]
    ready = [ln.split()[0] for ln in lines if ln.split()[-1] == "device"]
    unauthorized = [ln.split()[0] for ln in lines if ln.split()[-1] == "unauthorized"]
    return ready, unauthorized, len(lines)


def check_headset() -> CheckResult:
    """The Quest headset over USB (`adb devices`)."""
    adb = shutil.which("adb")
    if adb is None:
        return CheckResult(
            "headset (adb)",
            "info",
            "adb not installed",
            "on a collection station: apt-get install adb, enable developer mode on the headset",
        )
    _rc, text = run_command([adb, "devices"], timeout_s=15)
    ready, unauthorized, n = parse_adb_devices(text)
    if ready:
        return CheckResult("headset (adb)", "ok", f"reachable: {ready}")
    return CheckResult(
        "headset (adb)",
        "warn" if unauthorized else "info",
        f"no device ready ({n} listed{', unauthorized: ' + str(unauthorized) if unauthorized else ''})",
        "accept the USB debugging prompt in the headset" if unauthorized else "connect the headset over USB",
    )


def station_checks(can_listen_s: float = 0.3) -> list[CheckResult]:
    """Every station check: CAN interfaces and motor traffic, cameras, headset."""
    return [*check_can(can_listen_s), check_cameras(), check_headset()]
