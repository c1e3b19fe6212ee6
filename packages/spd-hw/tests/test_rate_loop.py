import itertools

import pytest

from spd_hw._errors import ConfigError
from spd_hw._rate_loop import RateLoop


def test_loop_runs_the_requested_number_of_ticks_and_reports_stats():
    loop = RateLoop(200.0)
    calls = []
    loop.run(lambda: calls.append(1), lambda: False, max_ticks=40)
    s = loop.stats()
    assert len(calls) == 40 == s.ticks
    assert s.target_hz == 200.0
    assert 0 < s.rate_hz <= 200.0 * 1.05  # never faster than asked: absolute deadlines
    assert s.jitter_p50_us >= 0 and s.jitter_p99_us >= s.jitter_p50_us


def test_a_tick_longer_than_the_period_counts_overruns_without_bursting():
    import time

    loop = RateLoop(1000.0)
    stamps = []

    def slow():
        stamps.append(time.monotonic())
        time.sleep(0.005)

    loop.run(slow, lambda: False, max_ticks=5)
    assert loop.overruns >= 5 * 4  # each 5 ms tick misses at least four 1 ms deadlines
    assert all(b - a >= 0.005 for a, b in itertools.pairwise(stamps))


def test_stop_is_checked_before_every_tick():
    loop = RateLoop(100.0)
    n = []
    loop.run(lambda: n.append(1), lambda: len(n) >= 3)
    assert len(n) == 3


def test_bad_rates_are_rejected():
    with pytest.raises(ConfigError):
        RateLoop(0.0)
