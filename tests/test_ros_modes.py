"""Time modes (real-time pacing, free-running) and the controller's refusal of unstable rates."""

from __future__ import annotations

import io
import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
from rclpy.context import Context

from amb_controller_node.controller_node import CONTROLLER_PREFIXES, ControllerNode
from ntzcb_sil.bag.read import run_config
from ntzcb_sil.run.graph import main_print, run_graph
from ntzcb_sim_node.core.config import ConfigError
from ntzcb_sim_node.plant_node import PlantNode
from ntzcb_sim_node.ros.wire import decode_sensor
from rosutil import config, params_for

pytestmark = pytest.mark.timeout(120)


# A rotor that stays put without a controller (no negative stiffness, no gravity) under soft gains, at 2 kHz:
# slow enough that the lockstep loop can run ahead of real time on this machine, and stable with any lag.
QUIET: dict[str, Any] = {"controller__rate_hz": 2000.0, "controller__force": True, "amb__kd": 0.0,
                         "rotor__gravity": 0.0, "controller__kp": 0.002, "controller__ki": 0.0,
                         "controller__kd": 1e-5, "rotor__speed_rpm": 10000.0}
DT = 1.0 / 2000.0


def _controller_that(monkeypatch: pytest.MonkeyPatch, sleep_at: int = -1, sleep_s: float = 0.0,
                     silent: range = range(0)) -> None:
    """The real controller node, but it blocks the (single-threaded) executor for ``sleep_s`` wall seconds at
    sample ``sleep_at`` and does not answer the samples in ``silent``."""
    original = ControllerNode._on_sample

    def on_sample(self: ControllerNode, raw: bytes) -> None:
        seq = decode_sensor(raw)[1]
        if seq == sleep_at:
            time.sleep(sleep_s)
        if seq not in silent:
            original(self, raw)

    monkeypatch.setattr(ControllerNode, "_on_sample", on_sample)


def test_realtime_never_ahead_of_wall_clock_and_counts_overruns(ros_domain: int,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """Paced: sample k is never integrated before t0 + k dt (wall). A 20 ms stall of the controller at sample
    50 puts the plant 40 periods behind: it catches up at most one period per step, each step an overrun
    (released more than dt/10 late); the summary's lateness and command age show the stall."""
    _controller_that(monkeypatch, sleep_at=50, sleep_s=0.02)
    paced: list[tuple[int, float, float]] = []  # (k, wall time after integrating [k-1, k), t0 of the run)
    advance = PlantNode._advance

    def spy(self: PlantNode, u: Any) -> None:
        advance(self, u)
        paced.append((self.loop.k, time.monotonic(), self._t0_run))

    monkeypatch.setattr(PlantNode, "_advance", spy)
    cfg = config(sim__initial_support="levitated", sim__duration=0.1, sim__time_mode="realtime", **QUIET)
    t0 = time.monotonic()
    res = run_graph(cfg, "levitated", None, in_process=True, wall_timeout=60)
    wall = time.monotonic() - t0
    assert res.ok, res.problems
    s = res.summary
    assert s["steps"] == 200 and s["sim_time"] == pytest.approx(0.1) and s["stopped"] == "duration"
    assert len(paced) == 200 and [k for k, _, _ in paced] == list(range(1, 201))
    early = [(k, t0_run + k * DT - now) for k, now, t0_run in paced if now < t0_run + k * DT]
    assert not early, f"integrated ahead of the wall clock: {early[:5]}"
    assert s["wall_time"] >= 0.1 and wall >= 0.1  # (behind after the stall, it catches up as fast as it can)
    assert s["real_time_factor"] == pytest.approx(s["sim_time"] / s["wall_time"], rel=1e-12)
    assert 0.0 < s["real_time_factor"] <= 1.0
    assert 39 <= s["overruns"] <= 200, s["overruns"]
    assert s["periods"] == 200 and s["overrun_us"] == pytest.approx(DT / 10 * 1e6)
    late, age = s["lateness_us"], s["command_age_us"]
    assert 0.0 <= late["p50"] <= late["p99"] <= late["max"] and 0.0 <= age["p50"] <= age["p99"] <= age["max"]
    assert late["max"] >= 1e6 * (0.02 - 2 * DT), late  # the period after the stall: released ~19 ms late
    assert age["max"] >= 1e6 * 0.02, age  # the command answering sample 50 came >= 20 ms after it
    assert late["p99"] > 1e6 * DT / 10  # 39+ of 200 periods were overruns
    assert s["late_from"]["1 dt"] >= 38 and s["late_from"]["0.1 dt"] >= s["overruns"]  # ~40 periods behind
    assert s["schedule_start_us"] >= 0.0


def test_realtime_bag_is_complete_and_keeps_the_pacing_summary(ros_domain: int, tmp_path: Path) -> None:
    """Recorded in-process in realtime (the pacer's spin inside the shared executor): the bag holds every
    sample and command (no DATA LOSS), its metadata the plant's summary with the lateness and overruns, and
    the run's printed line says them."""
    cfg = config(sim__initial_support="levitated", sim__duration=0.1, sim__time_mode="realtime", **QUIET)
    res = run_graph(cfg, "levitated", tmp_path / "bag", in_process=True, wall_timeout=60)
    assert res.ok, res.problems
    s = res.summary
    assert s["steps"] == s["periods"] == s["commands"] == 200
    meta = run_config(tmp_path / "bag")
    assert meta["record_complete"] == "true"
    assert meta["record_stats"]["messages"]["/sensors/displacement"] == 200
    kept = meta["run_summary"]
    assert kept["lateness_us"] == s["lateness_us"] and kept["overruns"] == s["overruns"]
    assert kept["command_age_us"] == s["command_age_us"] and kept["command_age_us"]["max"] > 0.0
    late = kept["lateness_us"]
    assert 0.0 <= late["p50"] <= late["p99"] <= late["max"]
    out = io.StringIO()
    main_print(res, out)
    assert f"overruns {s['overruns']:,} of 200 (" in out.getvalue() and "lateness p50/p99/max" in out.getvalue()
    lockstep = io.StringIO()
    main_print(type(res)(None, {"steps": 5, "sim_time": 0.1, "wall_time": 0.01, "real_time_factor": 10.0}, None),
               lockstep)
    assert "lateness" not in lockstep.getvalue() and "real-time factor 10.000" in lockstep.getvalue()


def test_free_running_reports_jitter_and_command_age(ros_domain: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """Free-running: a 10 ms block of the executor at sample 200 is one period >= 10 ms (jitter, overrun); 40
    samples the controller leaves unanswered (100..139) make the command held at least 40 samples old."""
    _controller_that(monkeypatch, sleep_at=200, sleep_s=0.01, silent=range(100, 140))
    cfg = config(sim__initial_support="levitated", sim__duration=0.2, sim__time_mode="free",
                 sim__max_command_age=10**6, **QUIET)
    res = run_graph(cfg, "levitated", None, in_process=True, wall_timeout=60)
    assert res.ok, res.problems
    s = res.summary
    assert s["steps"] == 400 and s["stopped"] == "duration" and s["timeouts"] == 0
    jit = s["period_jitter_us"]
    assert 0.0 <= jit["p50"] <= jit["p99"] <= jit["max"]
    assert jit["max"] >= 1e6 * (0.01 - DT), jit  # the blocked period
    assert jit["p50"] < jit["max"]  # one long period among normal ones
    assert 1 <= s["overruns"] < 400  # periods > 1.5 dt: at least the blocked one
    age = s["command_age_samples"]
    assert age["max"] >= 40 and 0 <= age["p50"] <= age["max"], age  # the unanswered samples
    assert s["commands"] <= 400 - 40  # 40 samples were never answered
    assert s["real_time_factor"] == pytest.approx(s["sim_time"] / s["wall_time"], rel=1e-12)


def test_controller_refuses_unstable_rate_with_margin(ros_domain: int) -> None:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        cfg = config(controller__rate_hz=5000.0)
        with pytest.raises(ConfigError) as err:
            ControllerNode(ctx, params_for(cfg, CONTROLLER_PREFIXES))
        msg = str(err.value)
        assert err.value.key == "controller.rate_hz"
        assert "UNSTABLE" in msg and "needs >=" in msg and "controller.force" in msg
        # Forced, it starts (and says why it is running anyway).
        forced = ControllerNode(ctx, params_for(config(controller__rate_hz=5000.0, controller__force=True),
                                                CONTROLLER_PREFIXES))
        assert not forced.report.stable
        forced.destroy_node()
        ok = ControllerNode(ctx, params_for(config(), CONTROLLER_PREFIXES))
        assert ok.report.stable and ok.report.growth["levitated"] < 0.0
        ok.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
