"""The real-time pacer (ntzcb_sim_node/core/pacing.py) on a fake clock: releases at the deadline, sleeps only
when far ahead, releases a late period at once, counts overruns; the lateness histogram's quantiles within
their stated error, in bounded memory."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ntzcb_sim_node.core.pacing import LINEAR_BIN, LINEAR_TOP, RATIO, DurationHistogram, Pacer

DT = 2.0 ** -14  # [s] ~61 µs; powers of two keep the fake clock's arithmetic exact
TICK = 2.0 ** -24  # [s] ~60 ns: what one clock read costs on the fake clock


class FakeClock:
    """Each read advances by TICK; ``sleep(d)`` advances by ``d + overshoot``; ``work(d)`` by ``d``."""

    def __init__(self, overshoot: float = 0.0) -> None:
        self.t = 0.0
        self.reads = 0
        self.sleeps: list[float] = []
        self.overshoot = overshoot

    def clock(self) -> float:
        self.reads += 1
        self.t += TICK
        return self.t

    def sleep(self, d: float) -> None:
        assert d > 0.0
        self.sleeps.append(d)
        self.t += d + self.overshoot

    def work(self, d: float) -> None:
        self.t += d


def _pacer(fake: FakeClock, margin: float = 8 * DT, overrun: float | None = None, dt: float = DT) -> Pacer:
    p = Pacer(dt, margin=margin, overrun=overrun, clock=fake.clock, sleep=fake.sleep)
    assert p.start(0.0) == 0.0
    return p


def test_a_period_ahead_is_released_exactly_at_its_deadline_by_spinning() -> None:
    fake = FakeClock()
    p = _pacer(fake)
    for k in range(1, 101):
        fake.work(DT / 4)  # a quarter of the period's budget used
        late = p.wait(k)
        assert late == 0.0 and fake.t == k * DT  # the spin ends on the deadline (multiples of TICK)
    assert fake.sleeps == []  # within the margin (8 periods): never slept
    assert p.overruns == 0 and p.periods == 100
    assert p.lateness.max == 0.0 and p.lateness.quantile(0.99) == 0.0


def test_far_ahead_it_sleeps_to_the_margin_then_spins() -> None:
    """Sleep to ``deadline - margin``; the sleep's overshoot (below the margin) is absorbed by the spin."""
    fake = FakeClock(overshoot=3 * DT)
    p = _pacer(fake, margin=4 * DT)
    late = p.wait(100)
    assert late == 0.0 and fake.t == 100 * DT
    assert fake.sleeps == [pytest.approx(100 * DT - TICK - 4 * DT, abs=1e-15)]
    # from then on each period is one period ahead, within the margin: no sleep, only the spin
    for k in range(101, 111):
        assert p.wait(k) == 0.0 and fake.t == k * DT
    assert len(fake.sleeps) == 1 and p.overruns == 0


def test_an_overshoot_beyond_the_margin_is_lateness() -> None:
    fake = FakeClock(overshoot=3 * DT)
    p = _pacer(fake, margin=DT)
    late = p.wait(50)
    assert late == pytest.approx(2 * DT + TICK, abs=1e-15)  # slept to 49 dt - TICK, woke 3 dt later
    assert p.overruns == 1 and p.lateness.max == late


def test_a_late_period_is_released_at_once_and_the_next_ones_recover() -> None:
    """A period 3.5 dt late goes at once (one clock read, no sleep); with dt/2 of work per period the lateness
    falls by dt/2 a period (the deadlines stay t0 + k dt) until the loop is on time again."""
    fake = FakeClock()
    p = _pacer(fake)  # margin 8 dt: once on time again, the spin (no sleep) releases at the deadline
    fake.work(4.5 * DT)
    reads = fake.reads
    late = p.wait(1)
    assert fake.reads == reads + 1 and fake.sleeps == []
    assert late == 3.5 * DT + TICK
    lates = [late]
    for k in range(2, 12):
        fake.work(DT / 2)
        lates.append(p.wait(k))
    # 3.5 dt late, then 3.0, 2.5, ... (plus the clock reads so far: one per late period) until on time
    expected = [max(3.5 * DT - i * DT / 2 + (i + 1) * TICK, 0.0) for i in range(11)]
    for i, (got, want) in enumerate(zip(lates, expected, strict=True)):
        assert got == pytest.approx(want, abs=1e-15), i
    assert lates[-1] == 0.0 and fake.sleeps == []
    assert p.overruns == 7  # 3.5 .. 0.5 dt late: each more than dt/10
    assert p.lateness.max == lates[0]


def test_overruns_are_periods_more_than_a_tenth_of_the_period_late() -> None:
    fake = FakeClock()
    p = _pacer(fake, margin=0.0)
    assert p.overrun == DT / 10
    fake.work(DT + DT / 10 - 4 * TICK)  # period 1: a tenth of a period late less 3 clock reads: not an overrun
    assert p.wait(1) == pytest.approx(DT / 10 - 3 * TICK, abs=1e-15)
    assert p.overruns == 0
    fake.work(DT + DT / 10)  # period 2: just over a tenth late
    assert p.wait(2) > DT / 10
    assert p.overruns == 1 and p.periods == 2
    s = p.summary()
    assert s["overruns"] == 1 and s["periods"] == 2 and s["overrun_us"] == pytest.approx(DT / 10 * 1e6)
    lat = s["lateness_us"]
    assert isinstance(lat, dict) and lat["max"] == pytest.approx(p.lateness.max * 1e6) and lat["max"] > 0.0


def test_an_explicit_overrun_bound_and_bad_arguments() -> None:
    fake = FakeClock()
    p = _pacer(fake, margin=0.0, overrun=2 * DT)
    fake.work(3 * DT - 2 * TICK)
    p.wait(1)  # 2 dt late less a clock read: not more than the bound
    fake.work(4 * DT)
    p.wait(2)  # 3 dt late
    assert p.overruns == 1
    with pytest.raises(ValueError, match="dt"):
        Pacer(0.0)
    with pytest.raises(ValueError, match="margin"):
        Pacer(DT, margin=-1e-6)


def _exact_quantile(values: np.ndarray, p: float) -> float:
    """Nearest rank: the smallest value with at least ceil(p n) values at or below it."""
    s = np.sort(values)
    return float(s[max(1, math.ceil(p * len(s))) - 1])


@pytest.mark.parametrize("scale", [2e-6, 40e-6, 3e-3, 0.5])
def test_quantiles_are_within_the_stated_error(scale: float) -> None:
    """Reported quantile q^: exact <= q^ <= exact + one bin (0.1 µs below 100 µs, 1 % above); max exact."""
    rng = np.random.default_rng(7)
    values = rng.exponential(scale, 20_000)
    values[:50] = 0.0
    h = DurationHistogram()
    for v in values.tolist():
        h.add(v)
    assert h.n == len(values) and h.max == float(values.max()) > 0.0
    for p in (0.01, 0.5, 0.9, 0.99, 0.999, 1.0):
        exact = _exact_quantile(values, p)
        got = h.quantile(p)
        width = LINEAR_BIN if exact < LINEAR_TOP else exact * (RATIO - 1.0)
        assert exact * (1 - 1e-12) <= got <= exact + width * (1 + 1e-9), (p, exact, got)
    assert h.quantile(1.0) == h.max
    us = h.summary_us()
    assert us["p50"] == pytest.approx(h.quantile(0.5) * 1e6) and us["max"] == pytest.approx(h.max * 1e6)
    assert 0.0 < us["p50"] <= us["p99"] <= us["max"]


def test_counts_from_a_lateness_at_bin_edges_are_exact() -> None:
    h = DurationHistogram()
    values = [0.0, 4.95e-6, 5.05e-6, 24.9e-6, 25.1e-6, 60e-6, 150e-6, 2e-3]
    for v in values:
        h.add(v)
    for x in (5e-6, 25e-6, 50e-6, 100e-6):
        assert h.count_from(x) == sum(v >= x for v in values), x
    assert h.count_from(0.0) == len(values) and h.count_from(1.0) == 0
    fake = FakeClock()
    p = _pacer(fake, margin=0.0)
    fake.work(1.6 * DT)  # period 1: 0.6 dt late
    p.wait(1)
    late_from = p.summary()["late_from"]
    assert late_from == {"0.1 dt": 1, "0.5 dt": 1, "1 dt": 0} and p.overruns == 1


def test_memory_is_bounded_and_huge_values_keep_an_exact_max() -> None:
    h = DurationHistogram()
    bins = len(h.counts)
    for i in range(200_000):
        h.add((i % 997) * 1e-6)
    h.add(1e4)  # beyond the top bin (100 s): the last bin, exact max
    assert len(h.counts) == bins and sum(h.counts) == h.n == 200_001
    assert h.max == 1e4 and h.quantile(1.0) == 1e4
    assert h.quantile(0.5) == pytest.approx(498e-6, rel=0.011)
    empty = DurationHistogram()
    assert empty.quantile(0.5) == 0.0 and empty.summary_us() == {"p50": 0.0, "p99": 0.0, "max": 0.0}
