import json
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

from spd_data import (
    EpisodeFormatError,
    IncompleteEpisodeError,
    InvalidConfigError,
    ReplayMismatchError,
    SchemaVersionError,
    SimEpisodeWriter,
    read_sim_episode,
    replay_sim_episode,
)


def build_robot_scene(task_sample):
    import spd_sim

    return spd_sim.robot_model()


def test_scripted_episode_replays_bit_exactly(tmp_path, record_sim_episode):
    path = record_sim_episode(tmp_path / "ep.h5", n_ticks=120)
    ep = read_sim_episode(path)
    assert ep.complete and ep.n_ticks == 120
    assert ep.task_sample["params"] == {"amp_rad": 0.3}
    assert ep.versions["spd_vr"] == "test" and "mujoco" in ep.versions
    assert [e.kind for e in ep.events] == ["checkpoint", "revert"]
    assert ep.reset[0] and ep.reset[60] and ep.reset.sum() == 2
    report = replay_sim_episode(ep, build_robot_scene)
    assert report.bit_exact
    assert report.ticks_compared == 118 and report.ticks_reset == 2
    # the robot actually moved: the replay compared non-trivial motion
    assert np.ptp(ep.robot_q_rad()[:, 0]) > 0.05


def test_replay_reports_the_tick_where_a_recorded_state_was_altered(tmp_path, record_sim_episode):
    path = record_sim_episode(tmp_path / "ep.h5", n_ticks=40, revert_at=None)
    ep = read_sim_episode(path)
    qvel0 = ep.state_layout["qvel"][0]
    ep.state[25, qvel0 + 3] += 1e-12
    with pytest.raises(ReplayMismatchError, match=r"tick 25 .*'qvel'"):
        replay_sim_episode(ep, build_robot_scene)
    report = replay_sim_episode(ep, build_robot_scene, strict=False)
    assert report.first_mismatch_tick == 25 and not report.bit_exact


def test_the_actuation_is_recorded_older_files_read_as_servo_and_other_actuations_do_not_replay(tmp_path):
    import mujoco

    import spd_sim

    model = spd_sim.robot_model()
    for name in ("servo", "FollowerActuation"):
        data = mujoco.MjData(model)
        with SimEpisodeWriter(tmp_path / f"{name}.h5", model, {"task": "t"}, actuation=name) as w:
            for i in range(3):
                w.append(10**9 + i * 16_666_667, spd_sim.home_qpos(), data, (False, False))
                data.ctrl[:56] = spd_sim.home_qpos()
                for _ in range(8):
                    mujoco.mj_step(model, data)
        assert read_sim_episode(tmp_path / f"{name}.h5").actuation == name
    assert replay_sim_episode(tmp_path / "servo.h5", build_robot_scene).ticks_compared == 2
    with pytest.raises(ReplayMismatchError, match=r"actuation 'FollowerActuation', not 'servo'"):
        replay_sim_episode(tmp_path / "FollowerActuation.h5", build_robot_scene)
    with h5py.File(tmp_path / "FollowerActuation.h5", "r+") as f:  # a file written before the attribute
        del f.attrs["actuation"]
    assert read_sim_episode(tmp_path / "FollowerActuation.h5").actuation == "servo"
    for bad in ("", None, 3):
        with pytest.raises(InvalidConfigError, match="actuation must be a non-empty name"):
            SimEpisodeWriter(tmp_path / "bad.h5", model, {"task": "t"}, actuation=bad)
    assert not (tmp_path / "bad.h5").exists()


def test_replay_rejects_a_model_of_another_scene(tmp_path, record_sim_episode):
    import mujoco

    path = record_sim_episode(tmp_path / "ep.h5", n_ticks=5)
    other = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"
    )
    with pytest.raises(ReplayMismatchError, match=r"dims"):
        replay_sim_episode(path, lambda s: other)


def test_writer_refuses_to_overwrite_an_episode(tmp_path, record_sim_episode, robot):
    path = record_sim_episode(tmp_path / "ep.h5", n_ticks=3)
    with pytest.raises(EpisodeFormatError, match=r"overwrite"):
        SimEpisodeWriter(path, robot, {})


def test_file_of_another_schema_version_names_both_versions(tmp_path, record_sim_episode):
    path = record_sim_episode(tmp_path / "ep.h5", n_ticks=3)
    with h5py.File(path, "a") as f:
        f.attrs["schema_version"] = 7
    with pytest.raises(SchemaVersionError, match=r"version 7.*version 1") as e:
        read_sim_episode(path)
    assert str(path) in str(e.value)


def test_truncated_file_fails_naming_the_file(tmp_path, record_sim_episode):
    path = record_sim_episode(tmp_path / "ep.h5", n_ticks=300, revert_at=None)
    size = path.stat().st_size
    with open(path, "r+b") as f:
        f.truncate(size // 2)
    with pytest.raises(EpisodeFormatError) as e:
        read_sim_episode(path)
    assert str(path) in str(e.value)


def test_file_that_is_not_hdf5_fails_naming_the_file(tmp_path):
    path = tmp_path / "junk.h5"
    path.write_bytes(b"not an hdf5 file" * 100)
    with pytest.raises(EpisodeFormatError, match=r"junk.h5.*not a readable HDF5"):
        read_sim_episode(path)


def test_file_of_another_schema_is_rejected(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = "someone.else"
    with pytest.raises(EpisodeFormatError, match=r"schema is 'someone.else'"):
        read_sim_episode(path)


_KILLED_WRITER = r"""
import os, sys, time
import mujoco, numpy as np, spd_sim
from spd_data import SimEpisodeWriter
model = spd_sim.robot_model()
data = mujoco.MjData(model)
w = SimEpisodeWriter(sys.argv[1], model, {"task": "killed"})
i = 0
while True:
    w.append(10**9 + i * 16_666_667, spd_sim.home_qpos(), data, (False, False))
    data.ctrl[:56] = spd_sim.home_qpos()
    for _ in range(8):
        mujoco.mj_step(model, data)
    if w._rows.n_buffered == 0:
        print(w.n_ticks, flush=True)  # rows on disk after this flush
    i += 1
    time.sleep(1 / 240)
"""


def test_killed_writer_loses_at_most_the_rows_since_the_last_flush(tmp_path):
    path = tmp_path / "killed.h5"
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env=os.environ.copy(),
    )
    flushed = []
    try:
        for line in proc.stdout:
            flushed.append(int(line))
            if len(flushed) >= 4:
                break
    finally:
        proc.kill()
        proc.wait()
    with pytest.raises(IncompleteEpisodeError, match=r"no completion marker"):
        read_sim_episode(path)
    ep = read_sim_episode(path, allow_incomplete=True)
    assert not ep.complete
    # every row reported as flushed is on disk (flushes come every 0.5 s or 60 rows, whichever is first)
    assert ep.n_ticks >= flushed[-1]
    assert np.all(np.diff(ep.t_ns) == 16_666_667)
    assert json.loads(json.dumps(ep.task_sample)) == {"task": "killed"}


def test_episode_in_a_registry_scene_replays_bit_exactly_through_reconstruct(tmp_path, scripted):
    import mujoco

    from spd_sim import hand_object_contacts, home_qpos, tasks

    scene, sample = tasks.reset_task("jenga_tower", seed=3)
    model, data = scene.model, scene.data
    home = home_qpos()
    path = tmp_path / "jenga.h5"
    with SimEpisodeWriter(path, model, sample, robot_qpos_adr=scene.qpos_adr) as w:
        for i in range(45):
            touching = hand_object_contacts(scene)
            cmd = scripted(i, home)
            w.append(10**9 + i * 16_666_667, cmd, data, (bool(touching["left"]), bool(touching["right"])))
            data.ctrl[:56] = cmd
            for _ in range(8):
                mujoco.mj_step(model, data)
    ep = read_sim_episode(path)
    assert ep.task_sample["task"] == "jenga_tower" and ep.task_sample["seed"] == 3
    report = replay_sim_episode(ep, lambda s: tasks.reconstruct(s).model)
    assert report.bit_exact and report.ticks_compared == 44


_STALLED_WRITER = r"""
import sys, time
import mujoco, spd_sim
from spd_data import SimEpisodeWriter
model = spd_sim.robot_model()
data = mujoco.MjData(model)
w = SimEpisodeWriter(sys.argv[1], model, {"task": "stalled"})
for i in range(5):  # far fewer rows than a chunk: only the background flusher writes them
    w.append(10**9 + i * 16_666_667, spd_sim.home_qpos(), data, (False, False))
print("appended", flush=True)
time.sleep(600)  # a pause: no appends, no close
"""


def test_rows_reach_the_disk_while_the_writer_stalls_and_read_while_it_runs(tmp_path):
    import time

    path = tmp_path / "stalled.h5"
    proc = subprocess.Popen(
        [sys.executable, "-c", _STALLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "appended"
        n = 0
        for _ in range(600):  # wait for the background flush (expected within 0.5 s; generous ceiling)
            n = read_sim_episode(path, allow_incomplete=True).n_ticks
            if n == 5:
                break
            time.sleep(0.05)
        assert n == 5
        assert proc.poll() is None  # read while the writer is still running (SWMR)
    finally:
        proc.kill()
        proc.wait()
