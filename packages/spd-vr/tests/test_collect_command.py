"""`spd collect` end to end (`main(argv)`): the operator's calibration loaded and recorded; the --viser
debug view driving the wrists with its gizmos."""

import dataclasses
import time

import numpy as np

from spd_data import read_sim_episode
from spd_retarget import nominal_calibration, save_operator_calibration
from spd_sim import WRIST_SITES
from spd_vr._collect_command import main
from spd_vr._debug_view import ViserDebugView


def _save_operator(directory, name: str = "ana"):
    """An operator file whose maps differ from the nominal ones (5 % larger A)."""
    hands = {}
    for side in ("left", "right"):
        nominal = nominal_calibration(side)
        hands[side] = dataclasses.replace(nominal, operator=name, A=1.05 * nominal.A)
    return save_operator_calibration(name, hands, "webxr", directory)


def test_main_loads_the_operator_calibration_and_records_its_hash(tmp_path, free_port, capsys):
    saved = _save_operator(tmp_path / "operators")
    rc = main(
        [
            "--scene",
            "jenga",
            "--task",
            "jenga_tower",
            "--operator",
            "ana",
            "--operators-dir",
            str(tmp_path / "operators"),
            "--out",
            str(tmp_path / "episodes"),
            "--port",
            str(free_port),
            "--duration-s",
            "1.5",
            "--seed",
            "5",
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert f"http://localhost:{free_port}/?token=" in out
    assert f"operator ana, calibration {saved.path} (sha256 {saved.sha256[:12]})" in out
    (path,) = (tmp_path / "episodes").glob("*.h5")
    assert "jenga_tower_ana" in path.name
    ep = read_sim_episode(path, allow_incomplete=True)  # only the pedal's `done` completes an episode
    assert not ep.complete and ep.n_ticks > 30 and ep.task_sample["task"] == "jenga_tower"
    assert ep.versions["operator_calibration"] == "ana"
    assert ep.versions["operator_calibration_sha256"] == saved.sha256
    assert ep.versions["operator_calibration_version"] == "1"


def test_an_unknown_operator_is_refused_naming_the_known_ones(tmp_path, free_port, capsys):
    _save_operator(tmp_path, "bo")
    argv = ["--scene", "jenga", "--operators-dir", str(tmp_path), "--port", str(free_port)]
    assert main([*argv, "--operator", "ana", "--out", str(tmp_path / "episodes")]) == 2
    err = capsys.readouterr().err
    assert "no calibration for operator 'ana'" in err and "known operators: bo" in err
    assert "--operator nominal" in err and not (tmp_path / "episodes").exists()


def test_the_session_retargeter_uses_the_collection_calibration(tmp_path):
    from spd_vr import Collection, CollectionConfig, SimLoop

    saved = _save_operator(tmp_path)
    sim = SimLoop(Collection(CollectionConfig(scene="jenga", out_dir=None, calibration=saved)))
    for side in ("left", "right"):
        assert np.array_equal(sim.retargeter.calibrations[side].A, saved.hands[side].A)
    nominal = SimLoop(Collection(CollectionConfig(scene="jenga", out_dir=None)))
    assert nominal.collection.calibration.sha256 == "nominal"
    assert np.array_equal(nominal.retargeter.calibrations["left"].A, nominal_calibration("left").A)


def test_viser_gizmos_drive_the_wrists(make_server, free_port):
    server = make_server(record=False)
    view = ViserDebugView(server.sim, port=free_port)
    view.start()
    try:
        deadline = time.monotonic() + 30
        while not view.gizmos or view.frames_sent < 10:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        scene = server.sim.collection.scene
        site = scene.model.site(WRIST_SITES["left"]).id
        p0 = scene.data.site_xpos[site].copy()
        start = np.array(view.gizmos["left"].position)
        np.testing.assert_allclose(start, p0, atol=0.02)  # gizmo starts on the robot wrist
        view.gizmos["left"].position = tuple(start + np.array([0.05, 0.0, 0.06]))
        deadline = time.monotonic() + 30
        while np.linalg.norm(scene.data.site_xpos[site] - (p0 + [0.05, 0.0, 0.06])) > 0.02:
            assert time.monotonic() < deadline, scene.data.site_xpos[site] - p0
            time.sleep(0.05)
    finally:
        view.stop()
