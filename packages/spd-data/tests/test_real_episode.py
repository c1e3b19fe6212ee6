import h5py
import numpy as np
import pytest

from spd_data import (
    EpisodeFormatError,
    IncompleteEpisodeError,
    MissingStreamError,
    RealEpisodeWriter,
    SchemaVersionError,
    read_real_episode,
    scan_episodes,
)
from spd_data._schema import REAL_STREAMS


def test_real_episode_reads_every_stream_with_its_own_timestamps(tmp_path, make_real_episode):
    ep = read_real_episode(make_real_episode(tmp_path))
    assert set(ep.streams) == set(REAL_STREAMS)
    assert ep.metadata["task"] == "pour"
    arm = ep.streams["left_arm"]
    assert arm.rate_hz == 120.0 and arm.data["q_rad"].shape == (arm.n, 6)
    assert ep.streams["right_hand"].data["q_rad"].shape[1] == 22
    assert ep.streams["command"].data["command"].shape[1] == 56
    cam = ep.streams["cam_top"]
    assert len(cam.data["jpeg"]) == cam.n and cam.data["jpeg"][0][:2].tolist() == [0xFF, 0xD8]


def test_missing_stream_fails_naming_folder_and_stream(tmp_path, make_real_episode):
    ep = make_real_episode(tmp_path, skip=("right_hand",))
    with pytest.raises(MissingStreamError, match=r"right_hand") as e:
        read_real_episode(ep)
    assert str(ep) in str(e.value)


def test_episode_without_complete_marker_is_incomplete(tmp_path, make_real_episode):
    ep = make_real_episode(tmp_path, complete=False)
    with pytest.raises(IncompleteEpisodeError, match=r"COMPLETE"):
        read_real_episode(ep)
    assert not read_real_episode(ep, allow_incomplete=True).complete


def test_stream_of_another_schema_version_names_both_versions(tmp_path, make_real_episode):
    ep = make_real_episode(tmp_path)
    with h5py.File(ep / "left_arm.h5", "a") as f:
        f.attrs["schema_version"] = 2
    with pytest.raises(SchemaVersionError, match=r"version 2 found.*reads version 1") as e:
        read_real_episode(ep)
    assert "left_arm.h5" in str(e.value)


def test_stream_cut_mid_chunk_fails_naming_the_file(tmp_path, make_real_episode):
    ep = make_real_episode(tmp_path)
    path = ep / "cam_top.h5"
    with open(path, "r+b") as f:
        f.truncate(path.stat().st_size * 2 // 3)
    with pytest.raises(EpisodeFormatError) as e:
        read_real_episode(ep)
    assert "cam_top.h5" in str(e.value)


def test_non_monotonic_timestamps_are_rejected(tmp_path, make_real_episode):
    ep = make_real_episode(tmp_path)
    with h5py.File(ep / "command.h5", "a") as f:
        t = f["t_ns"][:]
        t[10] = t[9]
        f["t_ns"][:] = t
    with pytest.raises(EpisodeFormatError, match=r"command.h5.*not strictly increasing at sample 10"):
        read_real_episode(ep)


def test_wrong_dataset_shape_is_rejected(tmp_path, make_real_episode):
    ep = make_real_episode(tmp_path)
    with h5py.File(ep / "left_hand.h5", "a") as f:
        del f["q_rad"]
        f["q_rad"] = np.zeros((f["t_ns"].shape[0], 21))
    with pytest.raises(EpisodeFormatError, match=r"left_hand.h5.*'q_rad' has shape .*expected \(N, 22\)"):
        read_real_episode(ep)


def test_scan_skips_bad_episodes_reports_them_and_keeps_the_rest(
    tmp_path, make_real_episode, record_sim_episode
):
    make_real_episode(tmp_path, "good_real")
    make_real_episode(tmp_path, "no_hand", skip=("left_hand",))
    record_sim_episode(tmp_path / "sim" / "good_sim.h5", n_ticks=10)
    bad_sim = tmp_path / "sim" / "bad_sim.h5"
    bad_sim.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\0" * 64)
    good, bad = scan_episodes(tmp_path)
    assert sorted(g.episode_id for g in good) == ["good_real", "good_sim"]
    assert sorted(b.path.name for b in bad) == ["bad_sim.h5", "no_hand"]
    assert all(str(b.path) in b.error for b in bad)


def test_reference_writer_output_reads_back(tmp_path):
    with RealEpisodeWriter(tmp_path, "w0", {"scene": "lab"}) as w:
        for i in range(50):
            w.append("left_arm", 1000 + i * 8_333_333, q_rad=np.full(6, i * 0.01))
            w.append("cam_top", 1000 + i * 33_333_333, jpeg=np.array([0xFF, 0xD8, i], np.uint8))
    ep = read_real_episode(tmp_path / "w0", streams=("left_arm", "cam_top"))
    assert ep.streams["left_arm"].n == 50 and ep.streams["left_arm"].data["q_rad"][49, 0] == pytest.approx(
        0.49
    )
    assert ep.streams["cam_top"].data["jpeg"][7].tolist() == [0xFF, 0xD8, 7]


def test_the_writers_joint_datasets_name_their_units_and_joints(tmp_path):
    import h5py

    from spd_sim.joints import JOINT_NAMES

    with RealEpisodeWriter(tmp_path, "w1", {"scene": "lab"}) as w:
        for i in range(5):
            w.append("right_hand", 1000 + i * 8_333_333, q_rad=np.zeros(22), tau_nm=np.zeros(22))
            w.append("command", 1000 + i * 16_666_667, command=np.zeros(56))
    with h5py.File(tmp_path / "w1" / "right_hand.h5") as f:
        assert f["q_rad"].attrs["units"] == "rad" and f["tau_nm"].attrs["units"] == "N*m"
        assert tuple(f["q_rad"].attrs["joint_names"]) == JOINT_NAMES[34:56]
        assert f["t_ns"].attrs["units"] == "ns"
    with h5py.File(tmp_path / "w1" / "command.h5") as f:
        assert tuple(f["command"].attrs["joint_names"]) == JOINT_NAMES
