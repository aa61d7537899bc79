"""Real-time pacing of the loop (no rclpy): release period k at its deadline ``t0 + k dt``, record how late.

:class:`Pacer` ``wait(k)`` releases period k (the plant publishes sample k) at its deadline: when more than
``margin`` ahead it sleeps to ``deadline - margin`` (``time.sleep`` overshoots by ~65-100 µs here, p99
~100-390 µs, more under load: the margin absorbs that), then spins (busy-waits on the clock) to the
deadline. A period whose deadline has passed is released at once (no sleep, no spin): the lateness then
recovers over the following periods as far as they have slack (the deadlines stay ``t0 + k dt``; a late
period does not move the later ones).

Lateness = release time - deadline [s], >= 0. An **overrun** is a period released more than
``overrun`` late; the default is a tenth of the period (5 µs at 20 kHz, 20 µs at 5 kHz): a period that
late has lost a tenth of its computation budget, whereas a release within a few µs is what the spin gives
when the loop keeps up (one clock read is ~0.1 µs here).

The lateness goes into a :class:`DurationHistogram` of fixed size (bounded memory for runs of hours at
20 kHz): 0.1 µs bins up to 100 µs, then bins 1 % wide (geometric) up to 100 s, the rest in the last bin,
plus the exact maximum. A quantile is reported as the upper edge of its bin (clamped to the exact
maximum; in the last bin, the maximum): it is never below the exact nearest-rank quantile and at most
one bin above it: by 0.1 µs below 100 µs, by 1 % of the value above (up to 100 s).

The clock: ``time.perf_counter`` (Python's highest-resolution clock for intervals). On Linux it is
``clock_gettime(CLOCK_MONOTONIC)``, the same clock as ``time.monotonic`` (both 1 ns resolution, ~0.1 µs
per read measured here), so deadlines compare with ``time.monotonic`` readings.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

LINEAR_TOP = 100e-6  # [s] below this, bins of LINEAR_BIN
LINEAR_BIN = 0.1e-6  # [s]
N_LINEAR = round(LINEAR_TOP / LINEAR_BIN)  # 1000 bins
RATIO = 1.01  # geometric bins above LINEAR_TOP: each 1 % wider than the last
LOG_TOP = 100.0  # [s] top of the geometric bins; larger values go in the last bin (the max stays exact)
N_LOG = math.ceil(math.log(LOG_TOP / LINEAR_TOP) / math.log(RATIO))  # 1389 bins
_LOG_RATIO = math.log(RATIO)
_INV_BIN = 1.0 / LINEAR_BIN

DEFAULT_MARGIN = 0.5e-3  # [s] sleep only to this far before a deadline (sim.spin_margin)
OVERRUN_FRACTION = 0.1  # an overrun: released more than this fraction of the period late


def bin_upper(i: int) -> float:
    """Upper edge of bin ``i`` [s]."""
    if i < N_LINEAR:
        return (i + 1) * LINEAR_BIN
    return LINEAR_TOP * RATIO ** (i - N_LINEAR + 1)


class DurationHistogram:
    """Non-negative durations [s] in fixed bins (module docstring): count, exact max, quantiles."""

    def __init__(self) -> None:
        self.counts = [0] * (N_LINEAR + N_LOG)
        self.n = 0
        self.max = 0.0

    def add(self, d: float) -> None:
        """Record one duration ``d`` [s] (negative values count as 0)."""
        if d < LINEAR_TOP:
            i = min(int(d * _INV_BIN), N_LINEAR - 1) if d > 0.0 else 0
        else:
            i = min(N_LINEAR + int(math.log(d / LINEAR_TOP) / _LOG_RATIO), N_LINEAR + N_LOG - 1)
        self.counts[i] += 1
        self.n += 1
        if d > self.max:
            self.max = d

    def quantile(self, p: float) -> float:
        """The ``p`` quantile (0 < p <= 1) [s]: the upper edge of the bin holding the nearest-rank value
        (rank ``ceil(p n)``), clamped to the exact max; 0.0 when empty."""
        if self.n == 0:
            return 0.0
        rank = max(1, math.ceil(p * self.n))
        seen = 0
        last = len(self.counts) - 1
        for i, c in enumerate(self.counts):
            seen += c
            if seen >= rank:
                return self.max if i == last else min(bin_upper(i), self.max)  # the last bin: unbounded above
        return self.max  # pragma: no cover - the counts sum to n

    def count_from(self, x: float) -> int:
        """Values in the bins from the one holding ``x`` [s] up: exact when ``x`` is a bin edge (multiples of
        0.1 µs below 100 µs), else it also counts the values of ``x``'s bin below ``x``."""
        if x <= 0.0:
            return self.n
        i = (min(int(x * _INV_BIN + 1e-9), N_LINEAR - 1) if x < LINEAR_TOP else
             min(N_LINEAR + int(math.log(x / LINEAR_TOP) / _LOG_RATIO + 1e-9), N_LINEAR + N_LOG - 1))
        return sum(self.counts[i:])

    def summary_us(self) -> dict[str, float]:
        """``{p50, p99, max}`` [µs]."""
        return {"p50": self.quantile(0.5) * 1e6, "p99": self.quantile(0.99) * 1e6, "max": self.max * 1e6}


class Pacer:
    """Releases period k at ``t0 + k dt`` [s] (module docstring); counts lateness and overruns.

    ``clock`` returns seconds, ``sleep`` takes seconds (injectable for tests). ``margin`` [s]: sleep only
    until this long before a deadline, spin the rest. ``overrun`` [s]: lateness beyond which a period is an
    overrun (default ``dt / 10``).
    """

    def __init__(self, dt: float, margin: float = DEFAULT_MARGIN, overrun: float | None = None,
                 clock: Callable[[], float] = time.perf_counter, sleep: Callable[[float], None] = time.sleep) -> None:
        if not dt > 0.0:
            raise ValueError(f"period dt must be > 0, not {dt!r}")
        if not margin >= 0.0:
            raise ValueError(f"margin must be >= 0, not {margin!r}")
        self.dt = dt
        self.margin = margin
        self.overrun = OVERRUN_FRACTION * dt if overrun is None else overrun
        self.clock = clock
        self._sleep = sleep
        self.t0 = 0.0
        self.lateness = DurationHistogram()
        self.overruns = 0

    def start(self, t0: float | None = None) -> float:
        """Set the deadline of period 0 (``t0`` [s] on ``clock``, default now); returns it."""
        self.t0 = self.clock() if t0 is None else t0
        return self.t0

    def wait(self, k: int) -> float:
        """Block until period ``k``'s deadline (at once if it has passed); returns its lateness [s]."""
        clock = self.clock
        deadline = self.t0 + k * self.dt
        now = clock()
        if deadline - now > self.margin:
            self._sleep(deadline - now - self.margin)
            now = clock()
        while now < deadline:
            now = clock()
        late = now - deadline
        self.lateness.add(late)
        if late > self.overrun:
            self.overruns += 1
        return late

    @property
    def periods(self) -> int:
        """Periods released so far."""
        return self.lateness.n

    def summary(self) -> dict[str, object]:
        """What a run reports: ``lateness_us`` {p50, p99, max}, ``overruns``, ``periods``, ``overrun_us``, and
        ``late_from`` {"0.1 dt", "0.5 dt", "1 dt"}: periods released that late or later (to one bin)."""
        late_from = {f"{f:g} dt": self.lateness.count_from(f * self.dt) for f in (0.1, 0.5, 1.0)}
        return {"lateness_us": self.lateness.summary_us(), "overruns": self.overruns, "periods": self.periods,
                "overrun_us": self.overrun * 1e6, "late_from": late_from}
