import json
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from spd_hw._errors import RecorderError, SpdHwError
from spd_hw._recorder import EPISODE_STREAMS, StreamRecorder, preflight_episode_root


def _arm_sample(i):
    z6 = np.full(6, float(i))
    return dict(
        q_rad=z6,
        dq_rad_s=z6,
        tau_nm=z6,
        q_target_rad=z6,
        motor_state=np.ones(6, np.uint8),
        temp_mosfet_c=np.full(6, 35.0),
        temp_rotor_c=np.full(6, 35.0),
        safety=0,
        fault=0,
        command_t_ns=i,
    )


def test_an_episode_has_the_documented_layout(tmp_path):
    rec = StreamRecorder(tmp_path, "ep1", {"operator": "ana", "task": "cup"}, min_free_bytes=0)
    for i in range(10):
        rec.append("command", 1000 + i, command=np.full(56, float(i)))
        rec.append("left_arm", 1000 + i, **_arm_sample(i))
        rec.append("cam_top", 1000 + i, jpeg=np.arange(5 + i, dtype=np.uint8), publish_t_ns=2000 + i)
    rec.close()
    ep = tmp_path / "ep1"
    assert (ep / "COMPLETE").exists()
    meta = json.loads((ep / "episode.json").read_text())
    assert (
        meta["operator"] == "ana" and meta["samples"]["command"] == 10 and meta["stop_ns"] > meta["start_ns"]
    )
    assert "h5py" in meta["software_versions"]
    with h5py.File(ep / "command.h5") as f:
        assert f.attrs["schema"] == "spd.real_episode" and f.attrs["schema_version"] == 1
        assert f.attrs["stream"] == "command" and f.attrs["rate_hz"] == 60.0
        assert f["t_ns"].dtype == np.int64 and f["command"].shape == (10, 56)
        assert f["command"].chunks is not None
    with h5py.File(ep / "cam_top.h5") as f:
        assert h5py.check_vlen_dtype(f["jpeg"].dtype) == np.uint8
        assert [len(x) for x in f["jpeg"][:]] == [5 + i for i in range(10)]
    with h5py.File(ep / "left_arm.h5") as f:
        assert f["q_rad"].shape == (10, 6) and f["safety"].shape == (10,)
    for s in EPISODE_STREAMS:
        assert (ep / f"{s}.h5").exists()


def test_spd_data_reads_what_the_recorder_writes(tmp_path):
    spd_data = pytest.importorskip("spd_data")
    rec = StreamRecorder(tmp_path, "ep", min_free_bytes=0)
    for i in range(5):
        t = 10_000 + i
        rec.append("command", t, command=np.zeros(56))
        rec.append("left_arm", t, **_arm_sample(i))
        rec.append("right_arm", t, **_arm_sample(i))
        for s in ("left_hand", "right_hand"):
            rec.append(s, t, q_rad=np.zeros(22), q_target_rad=np.zeros(22))
        for s in ("cam_top", "cam_left_wrist", "cam_right_wrist"):
            rec.append(s, t, jpeg=np.ones(3, np.uint8), publish_t_ns=t)
    rec.close()
    ep = spd_data.read_real_episode(tmp_path / "ep")
    assert ep.complete and ep.streams["left_arm"].n == 5


def test_non_increasing_timestamps_are_dropped_and_counted(tmp_path):
    rec = StreamRecorder(tmp_path, "ep", streams=("command",), min_free_bytes=0)
    assert rec.append("command", 5, command=np.zeros(56))
    assert not rec.append("command", 5, command=np.zeros(56))
    rec.close()
    assert json.loads((tmp_path / "ep" / "episode.json").read_text())["dropped"]["command"] == 1


def test_an_existing_episode_is_never_overwritten(tmp_path):
    StreamRecorder(tmp_path, "ep", streams=("command",), min_free_bytes=0).close()
    with pytest.raises(RecorderError, match="refusing to overwrite"):
        StreamRecorder(tmp_path, "ep", streams=("command",), min_free_bytes=0)


def test_unwritable_paths_and_full_disks_fail_before_recording(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(RecorderError, match="cannot be created"):
        preflight_episode_root(tmp_path / "file" / "episodes")
    with pytest.raises(RecorderError, match=r"cannot be created|not writable"):
        preflight_episode_root("/proc/spd-episodes")
    with pytest.raises(RecorderError, match="disk full"):
        preflight_episode_root(tmp_path, min_free_bytes=1 << 60)
    assert isinstance(RecorderError("x"), SpdHwError)


_WRITER = """
import sys, time, numpy as np
from spd_hw._recorder import StreamRecorder
rec = StreamRecorder(sys.argv[1], "ep", streams=("command", "cam_top"), min_free_bytes=0)
print("ready", flush=True)
while True:
    t = time.monotonic_ns()
    rec.append("command", t, command=np.full(56, t, dtype=float))
    rec.append("cam_top", t, jpeg=np.zeros(3000, np.uint8), publish_t_ns=t)
    time.sleep(1 / 120)
"""


def test_a_sigkilled_recorder_leaves_readable_files_up_to_one_second_before_the_kill(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path)], stdout=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"ready"
    time.sleep(2.0)
    t_kill = time.monotonic_ns()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    ep = tmp_path / "ep"
    assert not (ep / "COMPLETE").exists()
    for stream in ("command", "cam_top"):
        with h5py.File(ep / f"{stream}.h5", "r") as f:  # plain open: no SWMR flag, no h5clear
            t = f["t_ns"][:]
            assert len(t) > 60
            assert np.all(np.diff(t) > 0)
            assert t_kill - t[-1] <= 1e9  # the documented contract: <= 1 s lost
            data = f["command"][:] if stream == "command" else f["jpeg"][:]
            assert len(data) == len(t)  # every dataset of a file grows together
    spd_data = pytest.importorskip("spd_data")
    s = spd_data.read_real_stream(ep / "command.h5")
    assert s.n > 60


def test_a_nearly_full_disk_stops_the_recording_cleanly_keeping_every_sample(tmp_path):
    # The threshold is above any real free space: the first flush sees "nearly full" (real statvfs).
    rec = StreamRecorder(tmp_path, "ep", streams=("command",), min_free_bytes=0, stop_free_bytes=1 << 60)
    for i in range(10):
        rec.append("command", 100 + i, command=np.zeros(56))
    rec.flush()
    assert rec.closed and "disk nearly full" in rec.error
    assert not rec.append("command", 1000, command=np.zeros(56))  # nothing after the stop
    meta = json.loads((tmp_path / "ep" / "episode.json").read_text())
    assert "disk nearly full" in meta["error"] and not (tmp_path / "ep" / "COMPLETE").exists()
    with h5py.File(tmp_path / "ep" / "command.h5") as f:
        assert f["t_ns"].shape == (10,) and int(f["n_rows"][0]) == 10 and f["complete"][0] == 0


_LIMITED_WRITER = """
import json, resource, signal, sys, time, numpy as np
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
from spd_hw._recorder import StreamRecorder
rec = StreamRecorder(sys.argv[1], "ep", streams=("cam_top", "command"), min_free_bytes=0, flush_every_s=0.05)
resource.setrlimit(resource.RLIMIT_FSIZE, (2_000_000, 2_000_000))  # writes past 2 MB fail: EFBIG
rng = np.random.default_rng(0)
while not rec.closed:
    t = time.monotonic_ns()
    rec.append("cam_top", t, jpeg=rng.integers(0, 255, 20000, dtype=np.uint8), publish_t_ns=t)
    rec.append("command", t, command=np.zeros(56))
    time.sleep(0.002)
print(json.dumps({"error": rec.error}))
"""


def test_a_failing_write_stops_the_recording_without_crashing_and_keeps_the_other_streams(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", _LIMITED_WRITER, str(tmp_path)], capture_output=True, timeout=120
    )
    assert out.returncode == 0, out.stderr.decode()[-2000:]
    error = json.loads(out.stdout.decode().strip().splitlines()[-1])["error"]
    assert "cam_top.h5 failed" in error and "File too large" in error
    ep = tmp_path / "ep"
    assert "cam_top.h5 failed" in json.loads((ep / "episode.json").read_text())["error"]
    assert not (ep / "COMPLETE").exists()
    with h5py.File(ep / "command.h5") as f:  # the stream that did not fail is whole and closed
        n = int(f["n_rows"][0])
        assert n > 10 and f["command"][:n].shape == (n, 56) and np.all(np.diff(f["t_ns"][:n]) > 0)
