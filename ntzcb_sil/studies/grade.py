"""``ntzcb-sil grade SCENARIO``: the loop's input sensitivity measured per axis (ISO 14839-3), graded, with the
linear prediction beside it, and the vibration graded against the clearances (ISO 14839-2).

For every active AMB axis (``xb``, ``yb`` while the left AMB levitates; ``xs``, ``ys``) the controller's test
excitation (:mod:`ntzcb_sim_node.core.excitation`, a stepped sine on that axis's sensor input, the other
loops closed, the rotor at ``rotor.speed_rpm``) is run three times: a coarse logarithmic sweep from ``--f-min``
(default 10 Hz, well below the first rigid-body mode) to ``--f-max`` (default 0.95 of the Nyquist frequency),
then it refines (:func:`refine`): 21 points between the coarse neighbours of the largest measured ``|Gs|``,
then 11 points between the neighbours of each new maximum, until a sweep raises the maximum by less than 0.1 %
(at most six sweeps). When the predicted peak lies elsewhere, it is measured there too, the sweeps closing in
on its frequency until their spacing is below a quarter of its predicted half-power width, so that a peak
narrower than the coarse spacing is missed by neither. Each sweep divides the spacing by 5 and lengthens the windows so
that whole periods sit at that spacing (:func:`sweep_cycles`); once a sweep no longer raises the maximum, the
points are well inside the peak's half-power width and the measured peak (the largest measured value) is within
about 0.1 % of the maximum.
One baseline run without excitation (as long as the longest sweep) gives what is not the excitation's
(:mod:`ntzcb_sil.analysis.sensitivity`: ``Gs = 1 + (Y - Y0)/E`` per step) and the vibration grade.

Each step settles for ``--settle`` seconds (default: 9 time constants of the least damped closed-loop mode in
the band, from the linear model, within [0.02, 0.5] s), then is measured over a whole number of periods (at
least 8 and at least 10 ms). The scenario's scheduled failures are left out (the loop is graded as it runs);
the graded loop must be stable, the other support's loop need not be (:func:`graded_loop_check`).

Paths: ``batch`` (default) runs the pure cores (:func:`ntzcb_sil.run.batch_loop.run_batch`, the nodes' own
plant and controller cores); ``ros`` runs the real nodes for every sweep (``run_graph``, separate processes
unless ``--in-process``, each recorded to ``DIR/bags/``) and rebuilds the excitation from each bag's recorded
configuration and the samples' ``seq``. The lockstep loop is bit-identical on both paths, so are the numbers.

Output in ``--out`` (default ``out/grade/SCENARIO``): ``sensitivity.json`` (per axis: peak, its frequency, the
zone, the predicted peak and its frequency, and more), ``sensitivity.csv`` (every measured point with its
prediction), ``sensitivity.png`` (Bode magnitude of every axis with the zone boundaries), ``vibration.json``
and ``summary.md``.
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from amb_controller_node.core.closed_loop import DiscreteLaw, Law, growth_rates
from amb_controller_node.core.stability import GROWTH_TOL, loop_parameters
from ntzcb_sil.analysis import sensitivity as sens
from ntzcb_sil.analysis import zones
from ntzcb_sil.run import scenario as scen
from ntzcb_sil.run.config import RunConfig, validate
from ntzcb_sim_node.core.config import ConfigError, Value
from ntzcb_sim_node.core.excitation import AXES, Excitation, Step
from ntzcb_sim_node.core.loop import initial_support

FINE_POINTS = 21  # points of the fine sweep between the coarse neighbours of the maximum
FINER_POINTS = 11  # points of each finer sweep between the neighbours of the last sweep's maximum
REFINE_TOL = 1e-3  # finer sweeps until one raises the measured peak by less than this (relative)
MAX_REFINEMENTS = 6  # the fine and at most five finer sweeps per refined region
SETTLE_TIME_CONSTANTS = 9.0  # automatic settle: this many time constants of the least damped mode in the band
SETTLE_RANGE = (0.02, 0.5)  # [s]
VIBRATION_SETTLE = 0.02  # [s] the vibration grade leaves out the start from rest (as the report's windows)
EXTERNAL_SETTLE = 0.2  # [s] settle per step for a user's controller without a model (no modes to time it by)
NO_MODEL = "no model of the controller's law"


def load_model(path: str | Path) -> DiscreteLaw:
    """A user's controller's per-axis linear law (``--controller-model FILE``): JSON with ``rate_hz`` [Hz] and
    the discrete state space ``ad``, ``bd``, ``cd``, ``dd`` (lists of rows; ``i = K(z) v`` [A/m], the same law on
    every axis, unsaturated, without offsets): :class:`~amb_controller_node.core.closed_loop.DiscreteLaw`."""
    import json

    try:
        d = json.loads(Path(path).read_text())
        ad, bd, cd, dd = (np.array(d[k], dtype=float) for k in ("ad", "bd", "cd", "dd"))
        return DiscreteLaw(ad, bd, cd, dd, rate_hz=float(d["rate_hz"]))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError("--controller-model", str(path), f"must be a JSON file of rate_hz, ad, bd, cd, dd ({e})",
                          "command line") from None


class GradeError(RuntimeError):
    """A measurement run did not complete (exit code 1)."""


@dataclass(frozen=True)
class GradeOptions:
    path: str = "batch"  # batch | ros
    amplitude: float = 1.0e-6  # [m]
    f_min: float = 10.0  # [Hz]
    f_max: float = 0.0  # [Hz]; 0: 0.95 of the Nyquist frequency
    points: int = 48  # coarse sweep
    settle: float = 0.0  # [s]; 0: automatic
    cycles: int = 8
    window: float = 0.01  # [s]
    frequencies: tuple[float, ...] = ()  # given: measured there only, no refinement
    axes: tuple[str, ...] = ()  # default: the active ones
    in_process: bool = False  # ros path
    timeout: float = 3600.0  # ros path: wall seconds per run
    excite_at: str = "controller"  # the summing point (controller.excite_at): plant for a user's controller
    controller: tuple[str, ...] = ()  # a user's controller command (argv), run in place of ours (ros path)
    model: str = ""  # with controller: a JSON file of its per-axis discrete law (load_model), for the prediction


@dataclass
class AxisResult:
    axis: str
    f: np.ndarray  # measured frequencies, sorted [Hz]
    gs: np.ndarray  # complex
    distortion: np.ndarray
    predicted: np.ndarray  # complex, at f
    predicted_peak: float
    predicted_peak_hz: float
    stages: list[int] = field(default_factory=list)  # points per sweep

    @property
    def peak_index(self) -> int:
        return int(np.argmax(np.abs(self.gs)))

    def summary(self) -> dict[str, Any]:
        j = self.peak_index
        peak = float(abs(self.gs[j]))
        out = {"peak": peak, "peak_db": zones.db(peak), "peak_frequency_hz": float(self.f[j]),
               "zone": zones.sensitivity_zone(peak), "max_distortion": float(np.max(self.distortion)),
               "points": len(self.f), "sweeps": self.stages}
        if not math.isfinite(self.predicted_peak):  # a user's controller without a model of its law
            return {**out, "predicted_peak": None, "predicted_peak_frequency_hz": None, "predicted_zone": None,
                    "predicted_at_measured_peak": None, "max_relative_deviation": None,
                    "peak_relative_deviation": None, "prediction": NO_MODEL}
        rel = np.abs(self.gs - self.predicted) / np.abs(self.predicted)
        return {**out, "predicted_peak": self.predicted_peak, "predicted_peak_frequency_hz": self.predicted_peak_hz,
                "predicted_zone": zones.sensitivity_zone(self.predicted_peak),
                "predicted_at_measured_peak": float(abs(self.predicted[j])),
                "max_relative_deviation": float(np.max(rel)), "peak_relative_deviation": float(rel[j])}


# ------------------------------------------------------------------------------------------------ runners


Runner = Callable[[RunConfig, int, str], tuple[np.ndarray, RunConfig]]


def batch_runner(cfg: RunConfig, n: int, label: str) -> tuple[np.ndarray, RunConfig]:
    """``n`` samples of ``cfg`` on the pure cores: the readings (n, 4) and the configuration that ran."""
    from ntzcb_sil.run.batch_loop import run_batch

    tr = run_batch(cfg, n)
    if tr.stopped or len(tr.y) < n:
        raise GradeError(f"{label}: the run stopped at sample {len(tr.y)} of {n}: {tr.stopped}")
    return tr.y, cfg


def ros_runner(out: Path, in_process: bool, timeout: float, controller: Sequence[str] = ()) -> Runner:
    """A runner through the real nodes (``run_graph``), each run recorded to ``out/LABEL``; the readings and the
    configuration come back from the bag (the excitation is rebuilt from the bag's recorded parameters)."""

    def run(cfg: RunConfig, n: int, label: str) -> tuple[np.ndarray, RunConfig]:
        from ntzcb_sil.bag.read import read_bag, run_config
        from ntzcb_sil.run.graph import run_graph

        bag = out / label
        if bag.exists():
            raise ConfigError("--out", str(out), f"holds the bag {bag} already (bags are never overwritten)")
        res = run_graph(cfg, "grade", bag, in_process=in_process, quiet=True, wall_timeout=timeout,
                        controller=list(controller) or None)
        # A node slow to stop after its complete run (killed after 10 s) does not touch what the bag holds.
        late = [q for q in res.problems if q.endswith("ignored SIGTERM and was killed")]
        if res.interrupted or len(late) < len(res.problems) or res.summary.get("stopped") != "duration":
            raise GradeError(f"{label}: the ROS run failed: {'; '.join(res.problems) or 'interrupted'}")
        c = read_bag(bag, with_states=False)
        seq = np.asarray(c.sensors.seq)
        if len(seq) < n or not np.array_equal(seq[:n], np.arange(n)):
            raise GradeError(f"{label}: the bag holds {len(seq)} samples, not 0..{n - 1} in order")
        for q in late:
            print(f"ntzcb-sil grade: warning: {label}: {q} after its complete run (the bag holds every sample)",
                  file=sys.stderr)
        params = run_config(bag)["parameters"]
        return np.asarray(c.sensors.y[:n]), validate(params, source=str(bag))

    return run


# ------------------------------------------------------------------------------------------------ planning


def graded_config(cfg: RunConfig) -> RunConfig:
    """``cfg`` without its scheduled failures and without excitation (the loop as it runs)."""
    flat: dict[str, Value] = {**cfg.flat, "failure.time": -1.0, "controller.excite_axis": ""}
    for k in ("kinds", "times", "targets", "durations", "values"):
        flat[f"failure.schedule_{k}"] = []
    return validate(flat, source="grade")


def graded_loop_check(cfg: RunConfig, sets: dict[str, Any], law: Law | None = None,
                      external: bool = False) -> tuple[RunConfig, str]:
    """The graded loop (the initial support's, no failure is scheduled) must be stable; the run's check of both
    supports (:func:`~ntzcb_sil.run.scenario.preflight`) may fail for the other one, which a grade never enters:
    then ``controller.force`` is set (the nodes would refuse otherwise) and a note says why."""
    support = initial_support(cfg)
    name = "levitated" if support.left_amb else "ntzcb"
    if external and law is None:  # a user's controller, no model of its law: nothing to check
        return cfg, ""
    s = growth_rates(cfg.plant, support, law or cfg.pid, cfg.sim.delay_samples, cfg.plant.rotor.speed_rpm)
    g = float(np.max(s.real))
    if g > GROWTH_TOL:
        rank = {"controller.rate_hz": 0, "sim.delay_samples": 1}  # then the gains, then the plant
        keys = sorted(loop_parameters(sets).items(),
                      key=lambda kv: rank.get(kv[0], 2 if kv[0].startswith("controller.") else 3))
        key, value = next(iter(keys), ("controller.rate_hz", cfg.pid.rate_hz))
        raise ConfigError(key, value, f"makes the graded {name} loop at {cfg.pid.rate_hz:g} Hz with "
                          f"{cfg.sim.delay_samples} sample(s) delay unstable (largest growth rate {g:+.3g} 1/s): "
                          "an unstable loop has no sensitivity to measure (zone D)", "grade")
    if external:  # our PID does not run: its preflight says nothing of this loop (run_graph skips it too)
        return cfg, ""
    try:
        scen.preflight(cfg, changed=sets)
    except ConfigError as e:
        note = (f"note: {e.bound.removeprefix('makes the ').split('; to run anyway')[0]}; the graded {name} loop is "
                "stable and the grade never leaves it: run with controller.force")
        return validate({**cfg.flat, "controller.force": True}, source="grade"), note
    return cfg, ""


def active_axes(cfg: RunConfig) -> list[str]:
    return list(AXES) if initial_support(cfg).left_amb else ["xs", "ys"]


def auto_settle(cfg: RunConfig, f_min: float, law: Law | None = None) -> float:
    """9 time constants of the least damped closed-loop mode at or above f_min / 2 (linear model; ``law``: the
    controller's, default our PID)."""
    s = growth_rates(cfg.plant, initial_support(cfg), law or cfg.pid, cfg.sim.delay_samples,
                     cfg.plant.rotor.speed_rpm)
    band = s[(np.abs(s) >= math.pi * f_min) & (s.real < 0)]
    sigma = float(np.min(-band.real)) if len(band) else 1.0 / SETTLE_RANGE[1]
    return min(max(SETTLE_TIME_CONSTANTS / sigma, SETTLE_RANGE[0]), SETTLE_RANGE[1])


def excited(cfg: RunConfig, axis: str, freqs: Sequence[float] | np.ndarray, opts: GradeOptions,
            settle: float) -> RunConfig:
    flat: dict[str, Value] = {**cfg.flat, "controller.excite_axis": axis, "controller.excite_signal": "stepped_sine",
                              "controller.excite_amplitude": opts.amplitude,
                              "controller.excite_frequencies": [float(f) for f in freqs],
                              "controller.excite_start": 0.0, "controller.excite_settle": settle,
                              "controller.excite_cycles": opts.cycles, "controller.excite_window": opts.window,
                              "controller.excite_at": opts.excite_at}
    ex = validate(flat, source="grade")
    n = Excitation(ex.excitation, ex.pid.rate_hz).end
    return validate({**flat, "sim.duration": n / ex.pid.rate_hz}, source="grade")


class Baseline:
    """The unexcited run, extended when a longer one is needed (the loop is causal: a prefix is the shorter run)."""

    def __init__(self, cfg: RunConfig, runner: Runner) -> None:
        self.cfg, self.runner = cfg, runner
        self.y = np.zeros((0, 4))
        self.runs = 0

    def get(self, n: int) -> np.ndarray:
        if len(self.y) < n:
            cfg = validate({**self.cfg.flat, "sim.duration": n / self.cfg.pid.rate_hz}, source="grade")
            self.runs += 1
            self.y, _ = self.runner(cfg, n, f"baseline-{self.runs}")
        return self.y[:n]


def measure(cfg: RunConfig, axis: str, freqs: Sequence[float] | np.ndarray, opts: GradeOptions, settle: float,
            runner: Runner, baseline: Baseline, label: str) -> sens.Estimate:
    """One stepped-sine run on ``axis`` at ``freqs`` and its estimate (the excitation rebuilt from what ran)."""
    run_cfg = excited(cfg, axis, freqs, opts, settle)
    ex0 = Excitation(run_cfg.excitation, run_cfg.pid.rate_hz)
    n = ex0.end
    y, ran = runner(run_cfg, n, label)
    ex = Excitation(ran.excitation, ran.pid.rate_hz)  # the recorded configuration's excitation
    steps: list[Step] = ex.steps
    e = np.array(ex.signal(range(n)))
    ch = AXES.index(axis)
    v = y[:n, ch]
    if ran.excitation.excite_at == "plant":  # the plant published v = y + e (what the controller saw): y = v - e
        v = v - e
    return sens.stepped_sine_estimate(steps, v, e, baseline.get(n)[:, ch])


def sweep_cycles(plan: np.ndarray, rate_hz: float, cycles: int) -> int:
    """Periods per window for a sweep at ``plan``: enough that the frequencies a window of whole periods can
    hold (``p rate / n``, spaced about ``f^2 / (2 p rate)`` for ``p`` in ``[c, 2c]``) are 4 times finer than the
    plan's spacing (at most 4096)."""
    if len(plan) < 2:
        return cycles
    f = np.sort(plan)
    gaps = np.diff(f)
    local = np.maximum(np.minimum(np.r_[gaps, np.inf], np.r_[np.inf, gaps]), 1e-4 * f)  # nearest neighbour
    need = math.ceil(float(np.max(2.0 * f * f / (rate_hz * local))))
    return int(min(max(cycles, need), 4096))


def _neighbours(f: np.ndarray, j: int) -> tuple[float, float]:
    """The frequencies either side of ``f[j]`` (one spacing beyond the end when ``j`` is at an end)."""
    lo = float(f[j - 1]) if j > 0 else float(f[0] ** 2 / f[1])
    hi = float(f[j + 1]) if j < len(f) - 1 else float(f[-1] ** 2 / f[-2])
    return lo, hi


def brackets(f: np.ndarray, mag: np.ndarray, f_predicted: float) -> list[tuple[float, float]]:
    """Where to refine after the coarse sweep ``f`` (sorted): between the neighbours of the largest measured
    ``|Gs|``, and between those of the predicted peak if it lies outside them (a peak narrower than the coarse
    spacing is missed by neither)."""
    out = [_neighbours(f, int(np.argmax(mag)))]
    if math.isfinite(f_predicted) and not out[0][0] <= f_predicted <= out[0][1]:
        out.append(_neighbours(f, int(np.argmin(np.abs(np.log(f / f_predicted))))))
    return out


def refine(cfg: RunConfig, axis: str, bracket: tuple[float, float], opts: GradeOptions, settle: float,
           runner: Runner, baseline: Baseline, first: int, log: Callable[[str], None],
           centre: float | None = None, width: float = 0.0) -> list[sens.Estimate]:
    """Sweeps into ``bracket``: 21 points, then 11 between the neighbours of each new maximum (of the point
    nearest ``centre`` if given: the predicted peak), until a sweep raises the maximum by less than
    ``REFINE_TOL`` and, with a ``centre``, its spacing is below a quarter of ``width`` (the predicted peak's
    half-power width); at most ``MAX_REFINEMENTS`` sweeps, with windows long enough for whole periods at each
    sweep's spacing (:func:`sweep_cycles`)."""
    lo, hi = bracket
    best = 0.0
    out: list[sens.Estimate] = []
    for i in range(MAX_REFINEMENTS):
        plan = np.geomspace(lo, hi, FINE_POINTS if i == 0 else FINER_POINTS)
        est = _sweep(cfg, axis, plan, opts, settle, runner, baseline, first + i, log)
        out.append(est)
        j = int(np.argmax(np.abs(est.gs)))
        now = float(abs(est.gs[j]))
        fine_enough = centre is None or float(np.max(np.diff(plan))) < 0.25 * width
        if i >= 1 and now <= best * (1.0 + REFINE_TOL) and fine_enough:
            break  # this sweep did not raise the maximum by more than REFINE_TOL: resolved
        best = max(best, now)
        k = j if centre is None else int(np.argmin(np.abs(np.log(plan / centre))))
        lo, hi = _neighbours(plan, k)
    return out


def _sweep(cfg: RunConfig, axis: str, plan: np.ndarray, opts: GradeOptions, settle: float, runner: Runner,
           baseline: Baseline, number: int, log: Callable[[str], None]) -> sens.Estimate:
    t0 = time.monotonic()
    est = measure(cfg, axis, plan, replace(opts, cycles=sweep_cycles(plan, cfg.pid.rate_hz, opts.cycles)), settle,
                  runner, baseline, f"{axis}-sweep{number}")
    j = int(np.argmax(np.abs(est.gs)))
    log(f"  {axis} sweep {number}: {len(est.frequency_hz)} points {est.frequency_hz[0]:.4g}-"
        f"{est.frequency_hz[-1]:.4g} Hz, max |Gs| {abs(est.gs[j]):.4f} at {est.frequency_hz[j]:.5g} Hz "
        f"({time.monotonic() - t0:.1f} s)")
    return est


def grade_axis(cfg: RunConfig, axis: str, opts: GradeOptions, settle: float, runner: Runner, baseline: Baseline,
               f_max: float, log: Callable[[str], None], law: Law | None = None) -> AxisResult:
    """One axis graded; ``law``: the controller's linear law for the prediction (None: no prediction)."""
    ch = AXES.index(axis)
    speed = cfg.plant.rotor.speed_rpm
    support = initial_support(cfg)
    plan = np.array(opts.frequencies or np.geomspace(opts.f_min, f_max, opts.points), dtype=float)
    band = (min(opts.f_min, float(plan.min())), max(f_max, float(plan.max())))  # the predicted peak's band
    pk, f_pred = (math.nan, math.nan) if law is None else \
        sens.predicted_peak(cfg.plant, support, law, cfg.sim.delay_samples, speed, ch, *band)
    sweeps = [_sweep(cfg, axis, plan, opts, settle, runner, baseline, 1, log)]
    if not opts.frequencies:
        around = brackets(plan, np.abs(sweeps[0].gs), f_pred)
        sweeps += refine(cfg, axis, around[0], opts, settle, runner, baseline, 2, log)
        if len(around) > 1 and law is not None:  # the predicted peak lies elsewhere: measured there, to its width
            width = sens.half_power_width(cfg.plant, support, law, cfg.sim.delay_samples, speed, ch, f_pred, pk)
            sweeps += refine(cfg, axis, around[1], opts, settle, runner, baseline, len(sweeps) + 1, log,
                             centre=f_pred, width=width)
    f_all = [e.frequency_hz for e in sweeps]
    g_all = [e.gs for e in sweeps]
    d_all = [e.distortion for e in sweeps]
    stages = [len(e.frequency_hz) for e in sweeps]
    f = np.concatenate(f_all)
    g = np.concatenate(g_all)
    d = np.concatenate(d_all)
    order = np.argsort(f, kind="stable")
    f, g, d = f[order], g[order], d[order]
    pred = np.full(len(f), complex(math.nan, math.nan)) if law is None else \
        sens.predicted(cfg.plant, support, law, f, cfg.sim.delay_samples, speed, ch)
    return AxisResult(axis, f, g, d, pred, pk, f_pred, stages)


@dataclass
class GradeResult:
    scenario: str
    cfg: RunConfig
    opts: GradeOptions
    settle: float
    axes: dict[str, AxisResult]
    vibration: dict[str, dict[str, Any]]
    vibration_window: tuple[float, float]
    wall_s: float
    baseline_samples: int
    note: str = ""  # why controller.force was set (graded_loop_check), if it was
    law: Law | None = None  # the law of the prediction (our PID; a user's controller's model; None: none)

    def table(self) -> dict[str, dict[str, Any]]:
        return {a: r.summary() for a, r in self.axes.items()}


def grade(scenario: str, sets: dict[str, Any], opts: GradeOptions, out: Path,
          log: Callable[[str], None] = print) -> GradeResult:
    """Measure, predict and grade (see the module docstring); writes nothing (:func:`write` does)."""
    t0 = time.monotonic()
    external = bool(opts.controller)
    if opts.model and not external:
        raise ConfigError("--controller-model", opts.model, "is the model of a --controller's law: give --controller",
                          "command line")
    if external:  # a user's controller: the ros path, the excitation summed in the plant (it knows nothing of it)
        if opts.in_process:
            from ntzcb_sil.run.external import checked_controller

            checked_controller(opts.controller, in_process=True)  # refused: it runs as a process of its own
        opts = replace(opts, path="ros", excite_at="plant")
    cfg = graded_config(scen.resolve(scen.load(scenario), sets))
    law: Law | None = (load_model(opts.model) if opts.model else None) if external else cfg.pid
    if isinstance(law, DiscreteLaw) and law.rate_hz != cfg.pid.rate_hz:
        raise ConfigError("--controller-model", opts.model, f"is a law at {law.rate_hz:g} Hz, the run samples at "
                          f"controller.rate_hz = {cfg.pid.rate_hz:g} Hz", "command line")
    cfg, note = graded_loop_check(cfg, sets, law, external)
    if note:
        log(note)
    axes = list(opts.axes) or active_axes(cfg)
    inactive = [a for a in axes if a not in active_axes(cfg)]
    if inactive:
        raise ConfigError("--axes", ",".join(inactive), f"must be active AMB axes here: {', '.join(active_axes(cfg))}")
    nyq = 0.5 * cfg.pid.rate_hz
    f_max = opts.f_max or 0.95 * nyq
    if not opts.f_min < f_max < nyq:
        raise ConfigError("--f-max", f_max, f"must be above --f-min ({opts.f_min:g} Hz) and below the Nyquist "
                          f"frequency {nyq:g} Hz", "grade")
    settle = opts.settle or (auto_settle(cfg, opts.f_min, law) if law is not None else EXTERNAL_SETTLE)
    if opts.path == "ros" and (out / "bags").exists() and any((out / "bags").iterdir()):
        raise ConfigError("--out", str(out), "holds bags of an earlier grade already (bags are never overwritten)")
    runner = batch_runner if opts.path == "batch" else ros_runner(out / "bags", opts.in_process, opts.timeout,
                                                                  opts.controller)
    baseline = Baseline(cfg, runner)
    log(f"grade {scenario}: axes {', '.join(axes)}, {cfg.pid.rate_hz:g} Hz, delay {cfg.sim.delay_samples}, "
        f"{cfg.plant.rotor.speed_rpm:g} rpm, amplitude {opts.amplitude:g} m, settle {settle:.3f} s/step, "
        f"path {opts.path}" + (f", controller {shlex.join(opts.controller)} (excitation summed in the plant; "
                               f"{'prediction from ' + opts.model if law is not None else NO_MODEL})"
                               if external else ""))
    results = {a: grade_axis(cfg, a, opts, settle, runner, baseline, f_max, log, law) for a in axes}
    # vibration (ISO 14839-2): the unexcited run, after its start from rest
    y0 = baseline.get(max(len(baseline.y), round(cfg.sim.duration * cfg.pid.rate_hz)))
    k0 = math.ceil(VIBRATION_SETTLE * cfg.pid.rate_hz)
    vib = zones.vibration_grade(y0[k0:], cfg.flat)
    window = (k0 / cfg.pid.rate_hz, len(y0) / cfg.pid.rate_hz)
    return GradeResult(scenario, cfg, opts, settle, results, vib, window, time.monotonic() - t0, len(y0), note, law)


# ------------------------------------------------------------------------------------------------ command


def _floats(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError("--frequencies", text, "must be a comma-separated list of numbers [Hz]", "command line") \
            from None
    if not vals or not all(math.isfinite(v) and v > 0 for v in vals):
        raise ConfigError("--frequencies", text, "must list frequencies > 0 Hz", "command line")
    return vals


def options_of(args: argparse.Namespace) -> GradeOptions:
    axes = tuple(a.strip() for a in (args.axes or "").split(",") if a.strip())
    for a in axes:
        if a not in AXES:
            raise ConfigError("--axes", args.axes, f"must list axes among {', '.join(AXES)}", "command line")
    return replace(GradeOptions(), path=args.path, amplitude=args.amplitude, f_min=args.f_min,
                   f_max=args.f_max or 0.0, points=args.points, settle=args.settle or 0.0,
                   frequencies=_floats(args.frequencies) if args.frequencies else (), axes=axes,
                   in_process=args.in_process, model=str(getattr(args, "controller_model", None) or ""),
                   controller=tuple(_controller_argv(args.controller)) if getattr(args, "controller", None) else ())


def _controller_argv(command: str) -> list[str]:
    from ntzcb_sil.run.external import controller_argv

    return controller_argv(command)


def cmd_grade(args: argparse.Namespace) -> int:
    from ntzcb_sil.studies.grade_output import print_table, write

    sets = scen.parse_sets(args.sets)
    opts = options_of(args)
    out = Path(args.out) if args.out is not None else Path("out") / "grade" / scen.load(args.scenario).name
    try:
        res = grade(args.scenario, sets, opts, out)
    except GradeError as e:
        print(f"ntzcb-sil grade: error: {e}", file=sys.stderr)
        return 1
    write(res, out, sys.argv[1:])
    print_table(res)
    print(f"grade: {(out / 'summary.md').resolve()} ({res.wall_s:.1f} s)")
    return 0
