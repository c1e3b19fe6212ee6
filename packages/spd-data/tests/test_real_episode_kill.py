"""`RealEpisodeWriter` under SIGKILL at random times, and the reader salvaging damaged last rows.

The writer runs in a forked child that records every stream of a real episode at its nominal rate (JPEG-like
rows of 2-9 kB on the cameras) with each row's `t_ns` = `time.monotonic_ns()` at append. The parent kills it
with SIGKILL at a random time after the first flush, then opens each stream file with plain `h5py` (no SWMR
flag) and with `read_real_episode(allow_incomplete=True)`: every row below `n_rows` must read back, both ways
must agree, and when the writer had run for more than `LOSS_BOUND_S` each stream must hold a row younger
than `LOSS_BOUND_S` at the kill."""

from __future__ import annotations

import os
import random
import signal
import time

import h5py
import numpy as np
import pytest

from spd_data import REAL_STREAMS, RealEpisodeWriter, read_real_episode

LOSS_BOUND_S = 1.0
"""The promise: a SIGKILL loses at most the last second of every stream."""
TRIALS = 40


def _record_until_killed(root: str, episode_id: str, ready_w: int) -> None:
    rng = np.random.default_rng(os.getpid())
    w = RealEpisodeWriter(root, episode_id, {"task": "kill"}, flush_every_s=0.25)
    t0 = time.monotonic()
    tick = 0
    announced = False
    while True:
        now = time.monotonic_ns()
        for side in ("left", "right"):
            w.append(f"{side}_arm", now, q_rad=rng.normal(size=6), dq_rad_s=rng.normal(size=6))
            w.append(f"{side}_hand", now, q_rad=rng.normal(size=22))
        if tick % 2 == 0:
            w.append("command", now, command=rng.normal(size=56))
        if tick % 4 == 0:
            for cam in ("cam_top", "cam_left_wrist", "cam_right_wrist"):
                jpeg = rng.integers(0, 256, int(rng.integers(2_000, 9_000)), dtype=np.uint8)
                jpeg[:2] = (0xFF, 0xD8)
                w.append(cam, now, jpeg=jpeg)
        w.maybe_flush()
        if not announced and w.counts() and all(sf.n for sf in w.files.values()):
            os.write(ready_w, b"r")
            announced = True
        tick += 1
        time.sleep(max(0.0, t0 + tick / 120 - time.monotonic()))


def _run_and_kill(root, episode_id: str, after_s: float) -> tuple[int, float]:
    """Fork a writer, SIGKILL it `after_s` after its first flush; (kill time [monotonic ns], run time [s])."""
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: never returns into pytest
        try:
            os.close(ready_r)
            _record_until_killed(str(root), episode_id, ready_w)
        finally:
            os._exit(1)
    os.close(ready_w)
    assert os.read(ready_r, 1) == b"r"
    os.close(ready_r)
    t_ready = time.monotonic()
    time.sleep(after_s)
    t_kill_ns = time.monotonic_ns()
    os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    return t_kill_ns, time.monotonic() - t_ready


def _plain_h5py_rows(path) -> tuple[int, np.ndarray, int]:
    """(n_rows, t_ns[:n_rows], rows read of the data datasets), opened with plain h5py."""
    with h5py.File(path, "r") as f:
        n = int(f["n_rows"][0])
        t = f["t_ns"][:n]
        for name in f:
            if name not in ("t_ns", "n_rows", "complete"):
                rows = f[name][:n]
                assert len(rows) == n
                if h5py.check_vlen_dtype(f[name].dtype) is not None:
                    assert all(r[:2].tolist() == [0xFF, 0xD8] for r in rows)
    return n, t, n


def test_sigkill_at_random_times_loses_no_row_below_the_count_and_at_most_the_last_second(tmp_path):
    rnd = random.Random(14)
    worst_loss_s = 0.0
    for trial in range(TRIALS):
        after_s = rnd.uniform(0.0, 1.6)
        t_kill_ns, ran_s = _run_and_kill(tmp_path, f"k{trial}", after_s)
        ep_dir = tmp_path / f"k{trial}"
        assert not (ep_dir / "COMPLETE").exists()
        ep = read_real_episode(ep_dir, allow_incomplete=True)
        for stream in REAL_STREAMS:
            n, t_plain, _ = _plain_h5py_rows(ep_dir / f"{stream}.h5")
            st = ep.streams[stream]
            assert st.lost_rows == 0, (trial, stream)
            assert st.n == n > 0, (trial, stream)
            np.testing.assert_array_equal(st.t_ns, t_plain)
            loss_s = (t_kill_ns - int(t_plain[-1])) / 1e9
            if ran_s > LOSS_BOUND_S + 0.1:
                worst_loss_s = max(worst_loss_s, loss_s)
                assert loss_s <= LOSS_BOUND_S, (trial, stream, loss_s)
    print(f"worst loss over {TRIALS} kills: {worst_loss_s * 1e3:.0f} ms")


def _corrupt_last_heap_collection(path) -> None:
    data = bytearray(path.read_bytes())
    at = data.rfind(b"GCOL")
    assert at > 0
    data[at : at + 4] = b"XXXX"
    path.write_bytes(bytes(data))


def test_reader_salvages_a_stream_whose_last_rows_are_damaged(tmp_path):
    rng = np.random.default_rng(0)
    with RealEpisodeWriter(tmp_path, "dmg", flush_every_s=0.25) as w:
        for i in range(40):
            w.append("cam_top", 1000 + i * 33_333_333, jpeg=rng.integers(0, 256, 6_000, dtype=np.uint8))
            w.append("command", 1000 + i * 16_666_667, command=np.full(56, i * 0.01))
    _corrupt_last_heap_collection(tmp_path / "dmg" / "cam_top.h5")
    ep = read_real_episode(tmp_path / "dmg", streams=("cam_top", "command"))
    cam = ep.streams["cam_top"]
    assert 0 < cam.n < 40 and cam.lost_rows == 40 - cam.n
    assert len(cam.data["jpeg"]) == cam.n == len(cam.t_ns)
    assert ep.streams["command"].n == 40 and ep.streams["command"].lost_rows == 0


def test_a_sample_off_the_schema_is_rejected_before_buffering_and_later_rows_still_write(tmp_path):
    from spd_data import EpisodeFormatError

    with RealEpisodeWriter(tmp_path, "bad", streams=("left_arm",)) as w:
        w.append("left_arm", 1, q_rad=np.zeros(6))
        for bad in (np.zeros(7), np.full(6, np.nan), np.array(["a"] * 6), np.zeros((6, 1))):
            with pytest.raises(EpisodeFormatError, match=r"left_arm\.h5"):
                w.append("left_arm", 2, q_rad=bad)
        with pytest.raises(EpisodeFormatError, match=r"unknown \['x'\]"):
            w.append("left_arm", 2, q_rad=np.zeros(6), x=1)
        assert w.append("left_arm", 3, q_rad=np.ones(6))
        assert not w.append("left_arm", 3, q_rad=np.ones(6))  # t_ns not increasing: dropped
    ep = read_real_episode(tmp_path / "bad", streams=("left_arm",))
    assert ep.streams["left_arm"].n == 2
    assert ep.metadata["rejected"] == {"left_arm": 5} and ep.metadata["dropped"] == {"left_arm": 1}


def test_optional_datasets_round_trip_in_their_dtypes(tmp_path):
    with RealEpisodeWriter(
        tmp_path, "opt", streams={"left_arm": ("motor_state", "safety", "command_t_ns", "temp_rotor_c")}
    ) as w:
        for i in range(5):
            w.append(
                "left_arm",
                10 + i,
                q_rad=np.zeros(6),
                motor_state=np.ones(6, np.uint8),
                safety=np.uint8(2),
                command_t_ns=np.int64(7 + i),
                temp_rotor_c=np.full(6, 40.5, np.float32),
            )
    d = read_real_episode(tmp_path / "opt", streams=("left_arm",)).streams["left_arm"].data
    assert d["motor_state"].dtype == np.uint8 and d["safety"].tolist() == [2] * 5
    assert d["command_t_ns"].dtype == np.int64 and d["command_t_ns"][-1] == 11
    assert d["temp_rotor_c"].dtype == np.float32
