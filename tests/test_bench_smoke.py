"""``ntzcb-sil bench``: how the figures are assembled (rounds, medians, ratios inside a round) on known inputs,
and one real variant end to end, and the real-time figure's quick mode (two variants, 0.02 s each). No timing
is asserted. The whole bench with tiny counts (every variant: ping-pong, closed loops, plant core, recorder,
free-running, real time; ~30 % of the suite's time) runs only with ``NTZCB_FULL_BENCH_SMOKE=1``."""

from __future__ import annotations

import math
import os
import random
import statistics
from typing import Any

import pytest

from ntzcb_sil.bench import bench
from ntzcb_sil.bench.bench import ROUND, run_bench

pytestmark = pytest.mark.timeout(300)


def _fake_rounds(n: int) -> list[dict[str, float]]:
    """Round figures whose per-round ratios differ from the ratios of the medians."""
    rng = random.Random(3)
    return [{name: rng.uniform(1000.0, 9000.0) for name in ROUND} for _ in range(n)]


def test_bench_assembles_medians_and_per_round_ratios(monkeypatch: pytest.MonkeyPatch) -> None:
    rounds = _fake_rounds(5)
    it = iter(rounds)
    monkeypatch.setattr(bench, "_round", lambda _rng, _n, _d: next(it))
    monkeypatch.setattr(bench, "_core", lambda reps: {"runs": [{"reps": reps}]})
    monkeypatch.setattr(bench, "_free", lambda dur, rate: {"rate_hz": rate, "duration": dur})
    monkeypatch.setattr(bench, "_realtime", lambda v, dur: {"name": v.name, "duration": dur})
    r = run_bench(reps=5, n_pingpong=10, duration=0.01, free_duration=0.005, realtime_duration=0.25)
    assert r["rounds"] == rounds
    col = {name: [x[name] for x in rounds] for name in ROUND}
    pp = r["pingpong_round_trips_per_s"]["cross_process"]
    assert pp["median"] == statistics.median(col["pingpong_cross_process"]) and pp["n"] == 5
    assert (pp["min"], pp["max"]) == (min(col["pingpong_cross_process"]), max(col["pingpong_cross_process"]))
    loop = r["closed_loop_20kHz"]
    for name, ceiling in (("in_process", "in_process"), ("in_process_dds", "in_process"),
                          ("cross_process", "cross_process")):
        med = statistics.median(col[f"loop_{name}"])
        assert loop[name]["steps_per_s"]["median"] == med and loop[name]["real_time_factor"] == med / 20000.0
        per_round = [x[f"loop_{name}"] / x[f"pingpong_{ceiling}"] for x in rounds]
        assert loop[name]["ratio_to_pingpong_ceiling"]["median"] == statistics.median(per_round)
        # not the ratio of the medians: the figures are taken inside one round
        assert not math.isclose(statistics.median(per_round), med / statistics.median(col[f"pingpong_{ceiling}"]))
    for name in ("in_process", "cross_process"):
        cost = [1.0 - x[f"loop_{name}_bag"] / x[f"loop_{name}"] for x in rounds]
        assert r["recorder_overhead"][name]["overhead_fraction"]["median"] == statistics.median(cost)
    assert r["plant_core"] == {"runs": [{"reps": 2}]}  # 2 plant-core runs from 3 rounds on
    assert [f["rate_hz"] for f in r["free_running"]] == [20000.0, 2000.0]
    assert r["realtime"] == [{"name": v.name, "duration": 0.25} for v in bench.realtime_variants()]


def test_realtime_variants_take_a_controller_and_a_selection(monkeypatch: pytest.MonkeyPatch) -> None:
    """A user's controller is one more variant at the end (5 kHz, cross-process); ``only`` selects; the quick
    mode runs the real-time figure alone."""
    monkeypatch.setattr(bench, "EXAMPLE_CONTROLLER", bench.ROOT / "no-such-controller.py")
    assert bench.realtime_variants() == bench.REALTIME
    variants = bench.realtime_variants(["my_ctl", "--gain", "2"])
    assert variants[:-1] == bench.REALTIME
    last = variants[-1]
    assert last.controller == ("my_ctl", "--gain", "2") and last.rate_hz == 5000.0 and not last.in_process
    ran: list[tuple[str, float]] = []
    monkeypatch.setattr(bench, "_realtime", lambda v, dur: ran.append((v.name, dur)) or {"name": v.name})
    r = run_bench(reps=1, n_pingpong=1, duration=0.01, free_duration=0.01, realtime_duration=0.1,
                  realtime_controller=["my_ctl"], only_realtime=True)
    assert [n for n, _ in ran] == [v.name for v in bench.REALTIME] + ["cross_process_5kHz_controller"]
    assert {d for _, d in ran} == {0.1} and set(r) == {"machine", "realtime", "bench_wall_s"}
    ran.clear()
    bench.realtime_figure(0.2, only=("cross_process_5kHz",))
    assert ran == [("cross_process_5kHz", 0.2)]


def _check_realtime(f: dict[str, Any], duration: float) -> None:
    """Structure and consistency of one variant of the real-time figure (no timing)."""
    n = round(duration * f["rate_hz"])
    assert f["steps"] == f["periods"] == n and f["stopped"] == "duration" and not f["problems"]
    assert 0 <= f["overruns"] <= n and f["overrun_pct"] == pytest.approx(100.0 * f["overruns"] / n)
    assert f["overrun_us"] == pytest.approx(1e6 / f["rate_hz"] / 10)
    late, age, beyond = f["lateness_us"], f["command_age_us"], f["late_from"]
    assert 0.0 <= late["p50"] <= late["p99"] <= late["max"]
    assert beyond["0.1 dt"] >= f["overruns"] >= beyond["0.5 dt"] >= beyond["1 dt"] >= 0  # bins from dt/10 up
    assert 0.0 < age["p50"] <= age["p99"] <= age["max"]  # a command always comes after its sample
    # paced: never ahead of the wall clock
    assert 0.0 < f["real_time_factor"] <= 1.0 + 1e-9 and f["sim_time"] == pytest.approx(duration)
    assert all(x >= 0.0 for x in f["load_average_1min"]) and len(f["load_average_1min"]) == 2
    line = bench.realtime_line(f)
    assert f"overruns {f['overruns']} of {n} (" in line and f["name"] in line


def test_realtime_figure_quick_runs_the_real_loops(ros_domain: int) -> None:
    """The real-time figure's quick mode for real: in-process 20 kHz with a bag, cross-process 5 kHz."""
    figs = bench.realtime_figure(0.02, only=("in_process_20kHz_bag", "cross_process_5kHz"))
    assert [f["name"] for f in figs] == ["in_process_20kHz_bag", "cross_process_5kHz"]
    assert [f["rate_hz"] for f in figs] == [20000.0, 5000.0] and [f["in_process"] for f in figs] == [True, False]
    for f in figs:
        _check_realtime(f, 0.02)


def test_bench_round_runs_every_variant_once_in_a_shuffled_order(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[Any, ...]] = []

    def loop(duration: float, in_process: bool, bag: bool, sets: Any = None, intra: bool = True) -> float:
        calls.append(("loop", in_process, bag, intra, duration))
        return 1000.0 + len(calls)

    def ping(n: int, in_process: bool) -> float:
        calls.append(("ping", in_process, n))
        return 10.0

    import ntzcb_sil.bench.pingpong as pingpong

    monkeypatch.setattr(bench, "_loop_steps_per_s", loop)
    monkeypatch.setattr(pingpong, "ping_pong", ping)
    out = bench._round(random.Random(1), 100, 0.01)
    assert set(out) == set(ROUND)
    assert sorted(c for c in calls if c[0] == "ping") == [("ping", False, 100), ("ping", True, 400)]
    loops = [c for c in calls if c[0] == "loop"]
    # in-process pairs A B B A A B, cross-process A B B A; one in-process DDS run (4x as long in-process)
    assert [c[2] for c in loops if c[1] and c[3]] == [False, True, True, False, False, True]
    assert [c[2] for c in loops if not c[1]] == [False, True, True, False]
    assert [c for c in loops if c[1] and not c[3]] == [("loop", True, False, False, 0.04)]
    orders = set()
    for seed in range(6):
        calls.clear()
        bench._round(random.Random(seed), 100, 0.01)
        orders.add(tuple(c[:2] for c in calls))
    assert len(orders) > 1  # the blocks are shuffled


def test_one_bench_variant_runs_the_real_loop(ros_domain: int) -> None:
    """The in-process closed loop of the bench, for real: a finite, positive rate."""
    sps = bench._loop_steps_per_s(0.005, True, False)
    assert math.isfinite(sps) and sps > 0.0


@pytest.mark.skipif(os.environ.get("NTZCB_FULL_BENCH_SMOKE") != "1",
                    reason="the whole bench with tiny counts: set NTZCB_FULL_BENCH_SMOKE=1")
def test_bench_smoke(ros_domain: int) -> None:
    r = run_bench(reps=1, n_pingpong=200, duration=0.01, free_duration=0.005, realtime_duration=0.02)
    for name in ("in_process", "cross_process"):
        assert r["pingpong_round_trips_per_s"][name]["median"] > 0
    for name in ("in_process", "in_process_dds", "cross_process"):
        v = r["closed_loop_20kHz"][name]
        assert v["steps_per_s"]["median"] > 0 and v["real_time_factor"] > 0
    core = r["plant_core"]["runs"][0]
    assert core["plantsim"]["wall_s_per_sim_s"] > 0 and core["radau"]["wall_s_per_sim_s"] > 0
    assert set(r["recorder_overhead"]) == {"in_process", "cross_process"}
    assert [f["rate_hz"] for f in r["free_running"]] == [20000.0, 2000.0]
    assert all(f["steps"] > 0 for f in r["free_running"])
    assert [f["name"] for f in r["realtime"]] == [v.name for v in bench.realtime_variants()]
    for f in r["realtime"]:
        _check_realtime(f, 0.02)
