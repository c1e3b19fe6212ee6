"""`spd doctor`: check a collection or robot station and print what works and what to fix.

    spd doctor            every check; exit code 0 when the essentials work
    spd doctor --json     the same as one JSON object

Essentials (needed by every SPD job on this machine): Python >= 3.11, the six libraries import, MuJoCo
renders offscreen with at least one backend (EGL or OSMesa), the Menagerie robot models resolve.
Reported, never fatal: GPU/CUDA, and spd-hw's station checks (`spd_hw._station_check`: CAN interfaces and
motor traffic, cameras, the headset over adb), which this command only prints. Nothing sends on a network;
on a CAN interface the doctor only listens. The software checks live here, not in a library, so that they
still run when a library does not import.
"""

from __future__ import annotations

import argparse
import dataclasses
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
    """A software check; the same fields as spd-hw's `station_check.CheckResult`."""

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


def run_checks(listen_s: float = 0.3) -> list:
    """The software checks here, then spd-hw's station checks (`spd_hw._station_check`); if spd-hw itself
    does not import, one FAIL line says so instead of a traceback."""
    checks: list = [check_python(), *check_packages(), check_rendering(), check_menagerie(), check_gpu()]
    try:
        from spd_hw import station_checks
    except Exception as e:  # the doctor reports a broken install, it does not crash on it
        checks.append(
            Check(
                "station checks", "fail", f"spd_hw does not import: {type(e).__name__}: {e}", "run `uv sync`"
            )
        )
        return checks
    return checks + station_checks(listen_s)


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
