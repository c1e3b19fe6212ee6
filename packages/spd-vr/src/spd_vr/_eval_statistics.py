"""Interval statistics of an evaluation: success rates (Wilson score interval) and mean progress (normal).

Rates: `k` successes in `n` trials, p = k / n, standard error sqrt(p (1 - p) / n) (0 at p = 0 and p = 1,
which is why the interval is Wilson's, not p +- z SE: Wilson's stays informative at the boundaries, e.g.
0 of 20 gives [0, 0.161]). Means of bounded scores (normalized progress in [0, 1]): standard error
s / sqrt(n) with the sample standard deviation s (ddof = 1; undefined, NaN, for n = 1) and the normal
interval mean +- z SE clipped to [0, 1]. z = `Z_95` (two-sided 95 %).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from spd_vr._errors import InvalidConfigError

Z_95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile."""


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A point estimate with its standard error and a 95 % interval [low, high]."""

    value: float
    se: float
    low: float
    high: float


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial rate with `k` successes in `n` trials."""
    if n < 1 or not 0 <= k <= n:
        raise InvalidConfigError(f"a rate needs 0 <= successes <= trials and trials >= 1, got {k} of {n}")
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # exact ends at the boundaries (rounding would leave a 1e-18 lower end at k = 0)
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


def rate_estimate(k: int, n: int) -> Estimate:
    """k of n: rate, its standard error sqrt(p (1 - p) / n) and the Wilson 95 % interval."""
    low, high = wilson_interval(k, n)
    p = k / n
    return Estimate(p, math.sqrt(p * (1 - p) / n), low, high)


def mean_estimate(values: Sequence[float], bounds: tuple[float, float] = (0.0, 1.0)) -> Estimate:
    """Mean, its standard error s / sqrt(n) (ddof 1; NaN for one value) and mean +- z SE clipped to `bounds`."""
    x = np.asarray(values, dtype=np.float64)
    if x.ndim != 1 or x.size == 0 or not np.all(np.isfinite(x)):
        raise InvalidConfigError(f"a mean needs one or more finite values, got {x!r}")
    mean = float(x.mean())
    if x.size == 1:
        return Estimate(mean, math.nan, math.nan, math.nan)
    se = float(x.std(ddof=1) / math.sqrt(x.size))
    return Estimate(mean, se, max(bounds[0], mean - Z_95 * se), min(bounds[1], mean + Z_95 * se))
