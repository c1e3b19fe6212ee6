"""`spd teleop --graph station.json --operator NAME`: the leader of the station's graph loads the operator's
calibration and the recorder records it; a missing operator is refused naming the known ones."""

from __future__ import annotations

import dataclasses
import json

import pytest

from spd_apps.cmd_teleop import graph_with_operator
from spd_hw import GraphConfig, RobotTeleopConfig, build_robot_graph
from spd_retarget import CalibrationFileError, nominal_calibration, save_operator_calibration


def _station_graph(tmp_path):
    graph = build_robot_graph(RobotTeleopConfig(), tmp_path / "episodes", str(tmp_path / "run"))
    path = tmp_path / "station.json"
    path.write_text(graph.to_json())
    return path


def test_the_station_graph_gets_the_operator_calibration(tmp_path):
    hands = {s: dataclasses.replace(nominal_calibration(s), operator="ana") for s in ("left", "right")}
    saved = save_operator_calibration("ana", hands, "webxr", tmp_path / "ops")
    out = graph_with_operator(_station_graph(tmp_path), "ana", str(tmp_path / "ops"))
    data = json.loads(out.read_text())
    (leader,) = [p for p in data["processes"] if p["kind"] == "leader"]
    (recorder,) = [p for p in data["processes"] if p["kind"] == "recorder"]
    assert leader["params"]["operator_calibration"] == str(saved.path)
    assert (
        recorder["params"]["metadata"]["calibration"]["hands"]["operator_calibration_sha256"] == saved.sha256
    )
    GraphConfig.from_json(out.read_text())  # the launcher's own parse: the setting is valid


def test_a_missing_operator_is_refused(tmp_path):
    with pytest.raises(CalibrationFileError, match="known operators: none"):
        graph_with_operator(_station_graph(tmp_path), "ana", str(tmp_path / "ops"))
