"""`spd collect` end to end (`main(argv)`), and the --viser debug view driving the wrists with its gizmos."""

import time

import numpy as np

from spd_data import read_sim_episode
from spd_sim import WRIST_SITES
from spd_vr._collect_command import main
from spd_vr._debug_view import ViserDebugView


def test_main_runs_a_session_and_leaves_its_episode_readable(tmp_path, free_port, capsys):
    rc = main(
        [
            "--scene",
            "jenga",
            "--task",
            "jenga_tower",
            "--operator",
            "ana b",
            "--out",
            str(tmp_path),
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
    (path,) = tmp_path.glob("*.h5")
    assert "jenga_tower_ana-b" in path.name
    ep = read_sim_episode(path, allow_incomplete=True)  # only the pedal's `done` completes an episode
    assert not ep.complete and ep.n_ticks > 30 and ep.task_sample["task"] == "jenga_tower"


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
