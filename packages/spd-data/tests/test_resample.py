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
    a = resample(t, v, grid, "linear_causal")
    for k in (5, 17, 40):
        future = t > grid[k]
        v2 = v.copy()
        v2[future] = 1e6
        assert resample(t, v2, grid[k : k + 1], "linear_causal")[0] == a[k]


def test_linear_causal_beats_hold_on_a_moving_joint():
    rng = np.random.default_rng(1)
    period = 1e9 / 120
    t = np.round(np.arange(1200) * period + rng.uniform(0, 0.3 * period, 1200)).astype(np.int64)
    f = lambda t_ns: np.sin(2 * np.pi * 1.5 * t_ns * 1e-9)  # noqa: E731  1.5 Hz, ~9 rad/s peak
    grid = training_grid([t[0]], [t[-1]])
    err_hold = np.abs(resample(t, f(t), grid, "hold") - f(grid)).mean()
    err_lin = np.abs(resample(t, f(t), grid, "linear_causal", nominal_period_ns=period) - f(grid)).mean()
    assert err_lin < err_hold / 5  # measured: 0.0035 vs 0.028 rad mean error with 30 % timestamp jitter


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
