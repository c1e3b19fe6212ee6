"""`spd doctor`: check a collection or robot station and print what works and what to fix.

    spd doctor            every check; exit code 0 when the essentials work
    spd doctor --json     the same as one JSON object

Essentials (needed by every SPD job on this machine): Python >= 3.11, the six libraries import, MuJoCo
renders offscreen with at least one backend (EGL or OSMesa), the Menagerie robot models resolve.
Station checks (reported, never fatal): GPU/CUDA, CAN interfaces and motor traffic, cameras, the headset
over adb. Nothing here sends on a network; on a CAN interface the doctor only listens.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import importlib
import importlib.metadata
import json
import os
import platform
import shutil
import subprocess
import sys
from typing import Literal

Status = Literal["ok", "warn", "fail", "info"]

PACKAGES = (
    "spd-sim",
    "spd-retarget",
    "spd-hw",
    "spd-data",
    "spd-policy",
    "spd-vr",
    "spd",
    "mujoco",
    "mink",
    "numpy",
    "h5py",
    "torch",
    "pyzmq",
    "python-can",
    "websockets",
    "msgpack",
    "viser",
    "matplotlib",
)
LIBRARIES = ("spd_sim", "spd_retarget", "spd_hw", "spd_data", "spd_policy", "spd_vr")

_RENDER_PROBE = """
import mujoco
m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><light pos="0 0 1"/><geom size=".1"/></worldbody></mujoco>')
d = mujoco.MjData(m)
mujoco.mj_forward(m, d)
with mujoco.Renderer(m, 48, 64) as r:
    r.update_scene(d)
    img = r.render()
print(int(img.sum() > 0))
"""


@dataclasses.dataclass
class Check:
    name: str
    status: Status
    detail: str
    fix: str = ""
    essential: bool = False


def _run(cmd: list[str], timeout_s: float = 10.0, env: dict | None = None) -> tuple[int, str]:
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env)
        return p.returncode, (p.stdout + p.stderr).strip()
    except FileNotFoundError:
        return 127, f"{cmd[0]}: not found"
    except subprocess.TimeoutExpired:
        return 124, f"{' '.join(cmd)}: timed out after {timeout_s:.0f} s"


def check_python() -> Check:
    v = sys.version_info
    ok = v >= (3, 11)
    return Check(
        "python",
        "ok" if ok else "fail",
        f"{platform.python_version()} ({sys.executable})",
        "" if ok else "SPD needs Python >= 3.11: `uv python install 3.11` then `uv sync`",
        essential=True,
    )


def check_packages() -> list[Check]:
    out = []
    versions = []
    missing = []
    for name in PACKAGES:
        try:
            versions.append(f"{name} {importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            missing.append(name)
    out.append(
        Check(
            "packages",
            "ok" if not missing else "warn",
            ", ".join(versions) + (f"; not installed: {', '.join(missing)}" if missing else ""),
            "" if not missing else "run `uv sync` in the repository root",
        )
    )
    broken = []
    for lib in LIBRARIES:
        try:
            importlib.import_module(lib)
        except Exception as e:  # any import failure is what the doctor reports
            broken.append(f"{lib}: {type(e).__name__}: {e}")
    out.append(
        Check(
            "libraries import",
            "ok" if not broken else "fail",
            "all six import" if not broken else "; ".join(broken),
            "" if not broken else "run `uv sync`; then `uv run python -c 'import <lib>'` shows the traceback",
            essential=True,
        )
    )
    return out


def check_rendering() -> Check:
    results = {}
    for backend in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": backend}
        if backend == "osmesa":
            env["PYOPENGL_PLATFORM"] = "osmesa"
        rc, text = _run([sys.executable, "-c", _RENDER_PROBE], timeout_s=60, env=env)
        last = text.splitlines()[-1] if text else ""
        results[backend] = "ok" if rc == 0 and last == "1" else (last[-120:] or f"exit {rc}")
    working = [b for b, r in results.items() if r == "ok"]
    detail = "; ".join(f"{b}: {r}" for b, r in results.items())
    current = os.environ.get("MUJOCO_GL")
    fix = ""
    if not working:
        fix = "install EGL (apt-get install libegl1) or OSMesa (apt-get install libosmesa6) for headless rendering"
    elif current not in working:
        fix = f"export MUJOCO_GL={working[0]} (MUJOCO_GL is {current!r})"
    return Check(
        "mujoco offscreen rendering",
        "ok" if working else "fail",
        detail,
        fix,
        essential=True,
    )


def check_menagerie() -> Check:
    root = os.environ.get("MENAGERIE_ROOT")
    try:
        from spd_sim import robot_model

        m = robot_model()
        return Check(
            "menagerie models",
            "ok",
            f"i2rt_yam + sharpa_wave resolve (robot nq={m.nq}) from "
            + (f"MENAGERIE_ROOT={root}" if root else "the mujoco-menagerie cache"),
            essential=True,
        )
    except Exception as e:
        return Check(
            "menagerie models",
            "fail",
            f"{type(e).__name__}: {e}"[:300],
            "export MENAGERIE_ROOT=<a Menagerie checkout> (offline), or go online once so "
            "mujoco-menagerie downloads and caches i2rt_yam and sharpa_wave",
            essential=True,
        )


def check_gpu() -> Check:
    try:
        import torch
    except ImportError:
        return Check("gpu / cuda", "warn", "torch is not installed", "run `uv sync`")
    smi = shutil.which("nvidia-smi")
    if torch.cuda.is_available():
        names = [torch.cuda.get_device_name(i) for i in range(torch.cuda.device_count())]
        return Check(
            "gpu / cuda", "ok", f"torch {torch.__version__}, CUDA {torch.version.cuda}: {', '.join(names)}"
        )
    detail = f"torch {torch.__version__} sees no CUDA device (built with CUDA {torch.version.cuda})"
    if smi:
        rc, text = _run([smi, "-L"])
        detail += f"; nvidia-smi: {text.splitlines()[0] if text else rc}"
        fix = "a GPU is present but torch cannot use it: install a CUDA build of torch matching the driver"
    else:
        fix = "no NVIDIA GPU: training and Warp rendering run on CPU (slow); fine for `spd demo`"
    return Check("gpu / cuda", "info", detail, fix)


def can_interfaces() -> tuple[list[dict], str]:
    """CAN links from `ip -details -json link` (kind can / vcan), and how they were found."""
    ip = shutil.which("ip")
    if ip is None:
        return [], "`ip` not found (iproute2)"
    rc, text = _run([ip, "-details", "-json", "link"])
    if rc != 0:
        return [], f"ip link failed: {text[:120]}"
    try:
        links = json.loads(text)
    except json.JSONDecodeError:
        return [], "ip -json output unreadable"
    out = []
    for link in links:
        kind = (link.get("linkinfo") or {}).get("info_kind") or ""
        if link.get("link_type") == "can" or kind in ("can", "vcan"):
            out.append({"name": link["ifname"], "kind": kind or "can", "state": link.get("operstate", "?")})
    return out, f"{len(links)} links"


def check_can(listen_s: float) -> list[Check]:
    links, how = can_interfaces()
    detected = ""
    try:
        import can

        configs = can.detect_available_configs(interfaces=["socketcan"])
        detected = f"; python-can socketcan: {[c.get('channel') for c in configs]}"
    except Exception as e:  # python-can missing or no socketcan support on this OS
        detected = f"; python-can detect: {type(e).__name__}"
    if not links:
        return [
            Check(
                "can interfaces",
                "info",
                f"none ({how}){detected}",
                "on a robot station: plug in the USB-CAN adapters and `ip link set can0 up type can bitrate 1000000`",
            )
        ]
    checks = [
        Check(
            "can interfaces",
            "ok" if all(x["state"] in ("UP", "UNKNOWN") for x in links) else "warn",
            ", ".join(f"{x['name']} ({x['kind']}, {x['state']})" for x in links) + detected,
            "bring the interface up: `ip link set <if> up type can bitrate 1000000`"
            if any(x["state"] == "DOWN" for x in links)
            else "",
        )
    ]
    # Motor traffic: listen only. DM motors answer commands; an idle bus stays quiet, which is not an error.
    for x in links:
        if x["state"] == "DOWN":
            continue
        try:
            import can

            with can.Bus(interface="socketcan", channel=x["name"], receive_own_messages=False) as bus:
                ids = set()
                import time

                end = time.monotonic() + listen_s
                while time.monotonic() < end:
                    msg = bus.recv(timeout=0.05)
                    if msg is not None:
                        ids.add(msg.arbitration_id)
            checks.append(
                Check(
                    f"motor traffic on {x['name']}",
                    "ok" if ids else "info",
                    f"{len(ids)} CAN ids heard in {listen_s:.1f} s: {sorted(ids)[:16]}"
                    if ids
                    else f"no frames in {listen_s:.1f} s (DM motors reply only when commanded)",
                    "" if ids else "run `spd teleop` with the arms powered to see motor replies",
                )
            )
        except Exception as e:
            checks.append(Check(f"motor traffic on {x['name']}", "warn", f"{type(e).__name__}: {e}"))
    return checks


def check_cameras() -> Check:
    devices = sorted(glob.glob("/dev/video*"))
    try:
        import pyrealsense2 as rs  # optional vendor SDK

        n = len(rs.context().query_devices())
        rs_detail = f"pyrealsense2 {getattr(rs, '__version__', '?')}: {n} RealSense device(s)"
    except ImportError:
        rs_detail = "pyrealsense2 not installed"
        n = 0
    except Exception as e:
        rs_detail = f"pyrealsense2 error: {e}"
        n = 0
    status: Status = "ok" if (devices or n) else "info"
    return Check(
        "cameras",
        status,
        f"{len(devices)} video device(s) {devices[:6]}; {rs_detail}",
        ""
        if status == "ok"
        else "on a robot station: connect the three D405s (and `pip install pyrealsense2`)",
    )


def check_headset() -> Check:
    adb = shutil.which("adb")
    if adb is None:
        return Check(
            "headset (adb)",
            "info",
            "adb not installed",
            "on a collection station: apt-get install adb, enable developer mode on the headset",
        )
    _rc, text = _run([adb, "devices"], timeout_s=15)
    lines = [ln for ln in text.splitlines()[1:] if ln.strip() and not ln.startswith("*")]
    ready = [ln.split()[0] for ln in lines if ln.split()[-1] == "device"]
    unauthorized = [ln.split()[0] for ln in lines if ln.split()[-1] == "unauthorized"]
    if ready:
        return Check("headset (adb)", "ok", f"reachable: {ready}")
    return Check(
        "headset (adb)",
        "info" if not unauthorized else "warn",
        f"no device ready ({len(lines)} listed{', unauthorized: ' + str(unauthorized) if unauthorized else ''})",
        "accept the USB debugging prompt in the headset" if unauthorized else "connect the headset over USB",
    )


def run_checks(listen_s: float = 0.3) -> list[Check]:
    checks = [check_python(), *check_packages(), check_rendering(), check_menagerie(), check_gpu()]
    checks += check_can(listen_s)
    checks += [check_cameras(), check_headset()]
    return checks


MARK = {"ok": "ok  ", "warn": "WARN", "fail": "FAIL", "info": "--  "}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the report")
    parser.add_argument(
        "--can-listen-s", type=float, default=0.3, help="how long to listen on each CAN interface [s]"
    )


def run(args: argparse.Namespace) -> int:
    checks = run_checks(args.can_listen_s)
    essentials_ok = all(c.status != "fail" for c in checks if c.essential)
    if args.json:
        json.dump(
            {"essentials_ok": essentials_ok, "checks": [dataclasses.asdict(c) for c in checks]}, sys.stdout
        )
        sys.stdout.write("\n")
    else:
        for c in checks:
            print(f"[{MARK[c.status]}] {c.name}: {c.detail}")
            if c.fix:
                print(f"         fix: {c.fix}")
        print("essentials work" if essentials_ok else "essentials missing: fix the FAIL lines above")
    return 0 if essentials_ok else 1
