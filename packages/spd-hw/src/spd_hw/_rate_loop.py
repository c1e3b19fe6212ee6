"""A fixed-rate loop on absolute deadlines: keeps its rate, counts overruns, measures jitter.

Tick k is due at `t0 + k * period`. The loop sleeps until the deadline and calls the tick; jitter is how late
the call starts (wake-up latency). A tick that ends after the next deadline is an overrun: the missed
deadlines are skipped (no burst of catch-up ticks), and counted.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from spd_hw._errors import ConfigError


@dataclasses.dataclass
class LoopStats:
    """Achieved rate [Hz], tick count, overruns (missed deadlines) and start-jitter percentiles [us]."""

    rate_hz: float
    target_hz: float
    ticks: int
    overruns: int
    jitter_p50_us: float
    jitter_p99_us: float
    jitter_max_us: float

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


class RateLoop:
    """Call `tick()` at `rate_hz` until `should_stop()` is true (checked before every tick)."""

    def __init__(self, rate_hz: float, jitter_window: int = 4096):
        if not 0 < rate_hz <= 10_000:
            raise ConfigError(f"loop rate must be within (0, 10000] Hz, got {rate_hz}")
        self.rate_hz = float(rate_hz)
        self.period_ns = round(1e9 / rate_hz)
        self._jitter_ns = np.zeros(jitter_window, dtype=np.int64)
        self.ticks = 0
        self.overruns = 0
        self._t0_ns = 0
        self._t_last_ns = 0

    def run(
        self, tick: Callable[[], None], should_stop: Callable[[], bool], max_ticks: int | None = None
    ) -> None:
        self._t0_ns = time.monotonic_ns()
        deadline = self._t0_ns
        while not should_stop() and (max_ticks is None or self.ticks < max_ticks):
            now = time.monotonic_ns()
            if deadline > now:
                time.sleep((deadline - now) * 1e-9)
                now = time.monotonic_ns()
            self._jitter_ns[self.ticks % self._jitter_ns.size] = now - deadline
            self.ticks += 1
            tick()
            self._t_last_ns = now
            deadline += self.period_ns
            end = time.monotonic_ns()
            if end > deadline:
                missed = (end - deadline) // self.period_ns + 1
                self.overruns += int(missed)
                deadline += int(missed) * self.period_ns

    def stats(self) -> LoopStats:
        n = min(self.ticks, self._jitter_ns.size)
        j = self._jitter_ns[:n] / 1e3 if n else np.zeros(1)
        span_s = (self._t_last_ns - self._t0_ns) * 1e-9
        rate = (self.ticks - 1) / span_s if self.ticks > 1 and span_s > 0 else 0.0
        return LoopStats(
            rate_hz=rate,
            target_hz=self.rate_hz,
            ticks=self.ticks,
            overruns=self.overruns,
            jitter_p50_us=float(np.percentile(j, 50)),
            jitter_p99_us=float(np.percentile(j, 99)),
            jitter_max_us=float(j.max()),
        )
