import numpy as np
import pytest

from spd_data import read_real_episode, read_sim_episode
from spd_data._errors import InvalidConfigError
from spd_data._resample import grid_real_episode, grid_sim_episode, latest_index, resample, training_grid


def test_grid_runs_from_the_latest_start_to_the_earliest_end_at_30_hz():
    grid = training_grid([100, 5_000_000, 0], [2 * 10**9, 10**9 + 7, 3 * 10**9])
    assert grid[0] == 5_000_000 and grid[-1] <= 10**9 + 7 < grid[-1] + 33_333_334
    assert grid.size == 30  # 0 .. 29 * 33.3 ms fit in 0.995 s
    assert set(np.diff(grid).tolist()) <= {33_333_333, 33_333_334}


def test_hold_takes_the_latest_sample_at_or_before_each_grid_time():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.integers(5_000_000, 12_000_000, 400)).astype(np.int64)
    grid = training_grid([t[0]], [t[-1]])
    got = resample(t, t.astype(np.float64), grid, "hold")
    i = np.searchsorted(t, got)
    assert np.all(got <= grid)
    assert np.all(t[np.minimum(i + 1, t.size - 1)][:-1] > grid[:-1])


def test_linear_causal_never_reads_a_future_sample():
    t = np.arange(0, 2 * 10**9, 8_333_333, dtype=np.int64)
    v = np.sin(t * 1e-9)[:, None]
    grid = training_grid([t[0]], [t[-1]])
    a = resample(t, v, grid, "linear_causal", nominal_period_ns=8_333_333)
    for k in (5, 17, 40):
        future = t > grid[k]
        v2 = v.copy()
        v2[future] = 1e6
        t2 = t.copy()
        t2[future] += 4_000_000  # future intervals changed too: nothing about the future may matter
        got = resample(t2, v2, grid[k : k + 1], "linear_causal", nominal_period_ns=8_333_333)[0]
        assert got == a[k]


def test_linear_causal_beats_hold_on_a_moving_joint():
    rng = np.random.default_rng(1)
    period = 1e9 / 120
    t = np.round(np.arange(1200) * period + rng.uniform(0, 0.3 * period, 1200)).astype(np.int64)
    f = lambda t_ns: np.sin(2 * np.pi * 1.5 * t_ns * 1e-9)  # noqa: E731  1.5 Hz, ~9 rad/s peak
    grid = training_grid([t[0]], [t[-1]])
    err_hold = np.abs(resample(t, f(t), grid, "hold") - f(grid)).mean()
    err_lin = np.abs(resample(t, f(t), grid, "linear_causal", nominal_period_ns=period) - f(grid)).mean()
    assert err_lin < err_hold / 5  # measured: 0.0024 vs 0.026 rad mean error with 30 % timestamp jitter


def test_linear_causal_falls_back_to_hold_across_a_dropout():
    t = np.array([0, 10, 20, 1000, 1010], dtype=np.int64)
    v = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    assert resample(t, v, np.array([1005]), "linear_causal", nominal_period_ns=10)[0] == 3.0
    assert resample(t, v, np.array([1015]), "linear_causal", nominal_period_ns=10)[0] == pytest.approx(4.5)
    assert resample(t, v, np.array([1030]), "linear_causal", nominal_period_ns=10)[0] == 4.0  # stale: hold


def test_grid_time_before_the_first_sample_is_an_error():
    with pytest.raises(InvalidConfigError, match="precedes"):
        latest_index(np.array([10, 20]), np.array([5]))


def test_real_episode_resamples_to_30_hz_with_the_right_counts_and_timestamps(tmp_path, make_real_episode):
    ep = read_real_episode(make_real_episode(tmp_path, duration_s=3.0))
    g = grid_real_episode(ep)
    start = max(s.t_ns[0] for s in ep.streams.values())
    end = min(s.t_ns[-1] for s in ep.streams.values())
    assert g.t_ns[0] == start and g.t_ns[-1] <= end
    assert g.n_steps == (end - start) * 30 // 10**9 + 1
    assert set(np.diff(g.t_ns).tolist()) <= {33_333_333, 33_333_334}
    # the fixture's joint value is its own timestamp in seconds: linear in time, so causal extrapolation is exact
    base = 5_000_000_000
    # (from step 1: at step 0 a stream may have only one sample, which is then held)
    np.testing.assert_allclose(
        g.q_rad[1:], np.repeat(((g.t_ns[1:] - base) * 1e-9)[:, None], 56, 1), atol=1e-9
    )
    for cam, idx in g.source_index.items():
        t_cam = ep.streams[f"cam_{cam}"].t_ns
        assert np.all(t_cam[idx] <= g.t_ns) and np.all(
            t_cam[np.minimum(idx + 1, t_cam.size - 1)][:-1] > g.t_ns[:-1]
        )
    assert g.contact is None and g.scene == "kitchen"


def test_sim_episode_grid_takes_every_second_60_hz_tick(tmp_path, record_sim_episode):
    ep = read_sim_episode(record_sim_episode(tmp_path / "ep.h5", n_ticks=120))
    g = grid_sim_episode(ep)
    assert g.n_steps == 60
    np.testing.assert_array_equal(g.source_index["tick"], np.arange(0, 120, 2))
    np.testing.assert_array_equal(g.command, ep.command[::2])
    assert g.scene == "robot_only" and g.task == "wave"


def test_linear_causal_needs_the_streams_recorded_period():
    t = np.arange(0, 10**9, 8_333_333, dtype=np.int64)
    with pytest.raises(InvalidConfigError, match="rate_hz"):
        resample(t, np.zeros(t.size), t[3:5], "linear_causal")


@pytest.mark.parametrize(
    "since_periods, extrapolated_periods",
    [(0.99, 0.99), (1.01, 1 - 1e-7), (1.49, 1 - 1e-7), (1.51, 0.0)],  # follow, capped, capped, hold
)
def test_linear_causal_extrapolates_less_than_one_period_and_holds_after_a_dropout(
    since_periods, extrapolated_periods
):
    period = 10_000_000
    t = np.array([0, period, 2 * period], dtype=np.int64)  # regular samples; value = time in periods
    v = t / period
    g = np.array([2 * period + round(since_periods * period)])
    got = resample(t, v, g, "linear_causal", nominal_period_ns=period)[0]
    assert got == pytest.approx(2 + extrapolated_periods, abs=1e-12)
    assert got - 2 < 1.0  # never one period or more past the latest sample
    from spd_data._resample import HOLD_AFTER_PERIODS, MAX_EXTRAPOLATION_PERIODS

    assert (MAX_EXTRAPOLATION_PERIODS, HOLD_AFTER_PERIODS) == (1.0, 1.5)


def test_each_joint_stream_is_extrapolated_at_its_own_recorded_rate(tmp_path, make_real_episode):
    """A stream recorded at 60 Hz (rate_hz=60 in its file) is extrapolated 0.6 of its period past the last
    sample; at the schema's nominal 120 Hz that would be 1.2 periods (held)."""
    import h5py

    ep_dir = make_real_episode(tmp_path, duration_s=2.0)
    base = 5_000_000_000
    path = ep_dir / "left_arm.h5"
    with h5py.File(path, "r") as f:
        start = int(f["t_ns"][0])
    t = start + np.arange(0, 150) * 16_666_667  # 60 Hz, no jitter
    q = np.repeat(((t - base) * 1e-9)[:, None], 6, axis=1)  # value = time since base [s]
    with h5py.File(path, "r+") as f:
        f.attrs["rate_hz"] = 60.0
        for name in ("t_ns", "q_rad", "dq_rad_s", "tau_nm"):
            del f[name]
        f.create_dataset("t_ns", data=t.astype(np.int64))
        f.create_dataset("q_rad", data=q)
    g = grid_real_episode(read_real_episode(ep_dir))
    since = g.t_ns - t[np.searchsorted(t, g.t_ns, side="right") - 1]
    moving = (since > 0.55 * 16_666_667) & (g.t_ns > t[1])
    assert moving.any()
    # exact (linear data) where > 0.5 of a 120 Hz period old: only the recorded 60 Hz rate allows that
    np.testing.assert_allclose(g.q_rad[moving, 0], (g.t_ns[moving] - base) * 1e-9, atol=1e-9)


@pytest.mark.parametrize("age_periods, stale", [(1.49, False), (1.51, True)])
def test_a_held_camera_frame_older_than_the_limit_is_flagged_stale(
    tmp_path, make_real_episode, age_periods, stale
):
    import h5py

    from spd_data._resample import CAMERA_STALE_PERIODS

    assert CAMERA_STALE_PERIODS == 1.5
    ep_dir = make_real_episode(tmp_path, duration_s=2.0)
    g0 = grid_real_episode(read_real_episode(ep_dir))
    k = 20
    period = 1e9 / 30.0  # the fixture's camera rate_hz
    path = ep_dir / "cam_top.h5"
    with h5py.File(path, "r+") as f:
        t = f["t_ns"][:]
        frame = f["jpeg"][0]
        # the top camera delivers one frame at (grid k - age) and then nothing until grid k + 1 period
        t_hold = int(g0.t_ns[k] - age_periods * period)
        t_new = np.concatenate([t[t < t_hold], [t_hold], t[t > g0.t_ns[k] + period]]).astype(np.int64)
        del f["t_ns"], f["jpeg"]
        f.create_dataset("t_ns", data=t_new)
        ds = f.create_dataset("jpeg", shape=(len(t_new),), dtype=h5py.vlen_dtype(np.uint8))
        for i in range(len(t_new)):
            ds[i] = frame
    g = grid_real_episode(read_real_episode(ep_dir))
    assert g.frame_age_ns["top"][k] == pytest.approx(age_periods * period, abs=2)
    assert g.frame_stale_limit_ns["top"] == round(1.5 * period)
    assert bool(g.frame_stale["top"][k]) is stale
    assert not g0.frame_stale["top"].any()  # the fixture's regular frames are never stale
