"""`spd doctor` runs its software checks and spd-hw's station checks on this machine; passes when the essentials
work (the station checks themselves are tested in packages/spd-hw/tests/test_station_check.py)."""

from __future__ import annotations

import json

from spd_apps import cli


def test_doctor_reports_every_area_and_the_essentials_work_here(capsys):
    code = cli.main(["doctor", "--json"])
    report = json.loads(capsys.readouterr().out)
    names = [c["name"] for c in report["checks"]]
    for area in ("python", "packages", "libraries import", "mujoco offscreen rendering", "menagerie models",
                 "gpu / cuda", "can interfaces", "cameras", "headset (adb)"):  # fmt: skip
        assert area in names
    failing = [c for c in report["checks"] if c["essential"] and c["status"] == "fail"]
    assert failing == [] and report["essentials_ok"] is True
    assert code == 0
    every_status = {c["status"] for c in report["checks"]}
    assert every_status <= {"ok", "warn", "fail", "info"}
