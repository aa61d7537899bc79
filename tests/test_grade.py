"""Grading the loop: the test excitation, the sensitivity estimate, the linear prediction, the ISO 14839 zones.

* The excitation (ntzcb_sim_node/core/excitation.py) is a pure function of the sample index, zero when
  off, summed with the reading before the law, and a run with it off is bit-identical to one without it.
* The estimator (ntzcb_sil/analysis/sensitivity.py) is exact on a discrete test loop whose sensitivity is known
  in closed form, with a disturbance and a start-up transient that the baseline removes.
* On the real plant (batch path) the measured Gs agrees with closed_loop.input_sensitivity.
* The zones' boundaries; the grade command's files; the ros path gives the batch path's numbers.
"""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import numpy as np
import pytest

from amb_controller_node.core.closed_loop import input_sensitivity
from amb_controller_node.core.loop import ControllerLoop, controller_loop, controller_offsets
from ntzcb_sil.analysis import sensitivity as sens
from ntzcb_sil.analysis import zones
from ntzcb_sil.bag.diff import Tolerance, diff_bags, differs
from ntzcb_sil.bag.read import read_bag, run_config
from ntzcb_sil.cli import main as cli_main
from ntzcb_sil.replay.controller import replay_pure
from ntzcb_sil.report.report import write_report
from ntzcb_sil.run import scenario as scen
from ntzcb_sil.run.batch_loop import run_batch
from ntzcb_sil.run.config import RunConfig, validate
from ntzcb_sil.studies import grade as gr
from ntzcb_sim_node.core.config import ConfigError
from ntzcb_sim_node.core.excitation import Excitation, ExcitationParams, make_excitation, window_of
from ntzcb_sim_node.core.linear import linear_plant_model
from ntzcb_sim_node.core.loop import initial_support

SPEED = 10000.0


def _levitated(**extra: object) -> RunConfig:
    return validate({**scen.resolve(scen.load("levitated"), {"rotor.speed_rpm": SPEED}).flat, **extra}, "test")


def _stepped(freqs: list[float], **kw: object) -> ExcitationParams:
    return ExcitationParams(excite_axis="xs", excite_frequencies=freqs, **kw)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------------ excitation


def test_excitation_is_off_by_default_and_a_run_with_it_off_is_bit_identical() -> None:
    assert not validate({}).excitation.active and make_excitation(validate({}).excitation, 20000.0) is None
    assert controller_loop(validate({})).excitation is None
    a = run_batch(_levitated(), 3000)
    b = run_batch(_levitated(**{"controller.excite_frequencies": [270.0], "controller.excite_amplitude": 5e-6,
                                "controller.excite_signal": "chirp"}), 3000)  # every setting, but no axis
    assert np.max(np.abs(a.y)) > 1e-7  # the unbalance response: not an all-zero run
    assert np.array_equal(a.y, b.y) and np.array_equal(a.u, b.u)


def test_excitation_changes_the_run_only_from_its_first_sample() -> None:
    on = {"controller.excite_axis": "xs", "controller.excite_frequencies": [300.0], "controller.excite_start": 0.01}
    a = run_batch(_levitated(), 600)
    b = run_batch(_levitated(**on), 600)
    k0 = 200  # ceil(0.01 s * 20 kHz); the sine starts at sin(0) = 0, its first non-zero sample is k0 + 1
    assert np.array_equal(a.u[:k0 + 1], b.u[:k0 + 1]) and not np.array_equal(a.u[k0 + 1], b.u[k0 + 1])
    assert np.array_equal(a.y[:k0 + 2], b.y[:k0 + 2])  # the command of sample k acts on the readings from k + 1
    assert np.max(np.abs(b.y[k0 + 2:, 2] - a.y[k0 + 2:, 2])) > 1e-8


def test_the_excitation_is_summed_with_the_reading_before_the_law() -> None:
    cfg = _levitated(**{"controller.excite_axis": "xb", "controller.excite_frequencies": [500.0, 2000.0],
                        "controller.excite_settle": 0.001})
    ex = make_excitation(cfg.excitation, cfg.pid.rate_hz)
    assert ex is not None and ex.channel == 0
    with_exc = ControllerLoop(cfg.pid, controller_offsets(cfg), excitation=ex)
    plain = ControllerLoop(cfg.pid, controller_offsets(cfg))
    rng = np.random.default_rng(3)
    for k in range(400):
        y = rng.normal(0.0, 1e-6, 4)
        u_e = with_exc.on_sample(k, y)
        u_p = plain.on_sample(k, y + np.array([ex.value(k), 0.0, 0.0, 0.0]))
        assert u_e is not None and u_p is not None and np.array_equal(u_e, u_p)


@pytest.mark.parametrize("signal", ["stepped_sine", "multisine", "chirp"])
def test_excitation_is_a_pure_function_of_the_sample_index(signal: str) -> None:
    freqs = [1000.0, 3000.0] if signal == "chirp" else [40.0, 333.3, 2500.0]
    p = ExcitationParams(excite_axis="yb", excite_signal=signal, excite_amplitude=2e-6, excite_frequencies=freqs,
                         excite_start=0.005, excite_settle=0.01, excite_duration=0.05)
    a, b = Excitation(p, 20000.0), Excitation(p, 20000.0)
    n = 4000 if signal != "stepped_sine" else a.end + 50
    seq = a.signal(range(n))
    ks = list(range(n))
    random.Random(1).shuffle(ks)
    assert all(b.value(k) == seq[k] for k in ks)  # any order, another instance: the same bits
    e = np.array(seq)
    assert np.all(e[:100] == 0.0) and np.max(np.abs(e)) > 1e-6  # zero before excite_start (sample 100)
    bound = 2e-6 * (len(freqs) if signal == "multisine" else 1)
    assert np.max(np.abs(e)) <= bound * (1 + 1e-12)
    if signal != "multisine":
        assert np.all(e[a.end:] == 0.0)  # zero after the last step / the sweep
    if signal == "chirp":  # the zero crossings follow the log sweep: f0 D (r - 1) / ln r periods
        crossings = np.count_nonzero(np.diff(np.signbit(e[100:a.end]).astype(int)) != 0)
        assert crossings / 2 == pytest.approx(1000.0 * 0.05 * 2.0 / math.log(3.0), abs=1.0)


def test_stepped_sine_windows_hold_whole_periods_near_the_requested_frequency() -> None:
    rate = 20000.0
    for f in np.geomspace(10.0, 9500.0, 200):
        p, n = window_of(float(f), rate, 8, 0.01)
        c = max(8, math.ceil(f * 0.01))
        assert c <= p <= 2 * c and n > 2 * p and n >= 0.01 * rate * 0.99
        assert abs(p * rate / n - f) / f <= 0.5 / n + 1e-15
    ex = Excitation(_stepped([270.0, 1234.5], excite_amplitude=3e-6), rate)
    e = np.array(ex.signal(range(ex.end)))
    for s in ex.steps:  # the window's bin is the tone itself: amplitude A, and nothing else in the window
        x = sens.single_bin(e, s.window, s.n, s.cycles)
        assert abs(x) == pytest.approx(3e-6, rel=1e-12)
        tone = np.real(x * np.exp(2j * math.pi * s.cycles * np.arange(s.n) / s.n))
        assert np.max(np.abs(e[s.window:s.end] - tone)) < 1e-18


def test_excitation_parameters_are_validated_with_their_bounds() -> None:
    cases: list[tuple[dict[str, object], str, str]] = [
             ({"controller.excite_axis": "xa"}, "controller.excite_axis", "one of xb, yb, xs, ys"),
             ({"controller.excite_axis": "xb"}, "controller.excite_frequencies", "at least one frequency"),
             ({"controller.excite_axis": "xb", "controller.excite_frequencies": [10000.0]},
              "controller.excite_frequencies", "Nyquist"),
             ({"controller.excite_axis": "xb", "controller.excite_signal": "chirp",
               "controller.excite_frequencies": [10.0]}, "controller.excite_frequencies", "[start, stop]"),
             ({"controller.excite_amplitude": 0.01}, "controller.excite_amplitude", "(0, 1e-3]"),
             ({"controller.excite_cycles": 0}, "controller.excite_cycles", "integer in [1"),
             ({"controller.excite_signal": "noise"}, "controller.excite_signal", "one of")]
    for values, key, bound in cases:
        with pytest.raises(ConfigError) as err:
            validate(values, "test")
        assert err.value.key == key and bound in str(err.value), str(err.value)


# -------------------------------------------------------------------------------------------- the estimator


def _test_loop(e: np.ndarray, disturbance: bool) -> np.ndarray:
    """The controller's input v = y + e of a discrete loop: open-loop unstable plant y[k+1] = a y[k] + b u[k]
    (like the AMB's negative stiffness), proportional law u = -kc v; a disturbance and an initial offset."""
    a, b, kc = 1.02, 0.1, 5.0
    n = len(e)
    v = np.empty(n)
    y = 2e-6 if disturbance else 0.0
    for k in range(n):
        d = 3e-7 * math.sin(2 * math.pi * 0.0373 * k) if disturbance else 0.0
        v[k] = y + d + e[k]
        y = a * y + b * (-kc * v[k])
    return v


def test_the_estimate_is_exact_on_a_loop_of_known_sensitivity() -> None:
    rate = 1000.0
    p = ExcitationParams(excite_axis="xb", excite_frequencies=[2.0, 10.0, 37.3, 120.0, 250.0, 480.0],
                         excite_settle=0.1, excite_cycles=5)
    ex = Excitation(p, rate)
    e = np.array(ex.signal(range(ex.end)))
    v = _test_loop(e, disturbance=True)
    v0 = _test_loop(np.zeros_like(e), disturbance=True)
    est = sens.stepped_sine_estimate(ex.steps, v - e, e, v0)  # the reading y = v - e
    z = np.exp(2j * math.pi * est.frequency_hz / rate)
    exact = (z - 1.02) / (z - 1.02 + 5.0 * 0.1)  # S = 1 / (1 + kc G), G = b / (z - a)
    assert np.max(np.abs(est.gs - exact)) < 1e-9  # 37.3 Hz is the disturbance's frequency: removed as well
    assert np.max(est.distortion) < 1e-8
    raw = sens.stepped_sine_estimate(ex.steps, v - e, e)  # without the baseline the disturbance is in it
    assert abs(raw.gs[2] - exact[2]) > 0.05


def test_h1_of_a_multisine_on_the_known_loop() -> None:
    rate, tones = 1000.0, [10.0, 50.0, 120.0, 250.0, 400.0]
    ex = Excitation(ExcitationParams(excite_axis="xb", excite_signal="multisine", excite_frequencies=tones), rate)
    e = np.array(ex.signal(range(40000)))
    v = _test_loop(e, disturbance=False)
    f, h = sens.h1_estimate(e[2000:], v[2000:], rate, nperseg=1000)  # 1 Hz bins: every tone on a bin
    z = np.exp(2j * math.pi * np.array(tones) / rate)
    exact = (z - 1.02) / (z - 1.02 + 0.5)
    got = h[[int(np.argmin(np.abs(f - t))) for t in tones]]
    assert np.max(np.abs(got - exact) / np.abs(exact)) < 1e-3


# ------------------------------------------------------------------------------------------------ prediction


def test_predicted_sensitivity_is_the_continuous_loop_with_half_a_sample_of_delay() -> None:
    """An independent check of input_sensitivity: (I - G(s) K(s) e^{-sT/2})^-1 of the continuous model, which the
    digital loop approaches at frequencies well below Nyquist (ZOH ~ half a sample of delay)."""
    cfg = _levitated()
    m = linear_plant_model(cfg.plant, initial_support(cfg), SPEED)
    freqs = [10.0, 100.0, 270.0, 478.0, 1000.0]
    gd = input_sensitivity(cfg.plant, initial_support(cfg), cfg.pid, freqs, 0, SPEED)
    for f, g in zip(freqs, gd, strict=True):
        s = 2j * math.pi * f
        gp = m.c @ np.linalg.solve(s * np.eye(m.a.shape[0]) - m.a, m.bu)
        k = cfg.pid.gain * cfg.pid.gc(s) * np.exp(-s * 0.5 / cfg.pid.rate_hz)
        sc = np.linalg.inv(np.eye(4) - gp * k)
        assert np.allclose(np.abs(np.diag(g)), np.abs(np.diag(sc)), rtol=0.01), f
    assert abs(gd[2, 2, 2]) > 10.0  # the paper's PID: the right loop's lightly damped mode near 270 Hz


def test_measured_sensitivity_agrees_with_the_prediction_on_the_real_plant() -> None:
    """Batch path, levitated at 10,000 rpm, 1 µm: within 0.1 %. Why that close: at this amplitude the plant is
    linear (the AMB force law is linear in current and displacement, the commands stay far below the 3 A limit,
    no contact), the prediction is the same sampled-data loop (ZOH, Tustin, delay), the stepped-sine bin has no
    leakage and the baseline removes the 1X response; what is left is the 9-time-constant settling residue of
    the least damped mode (e^-9 ~ 1e-4) and the integrator's error."""
    base = gr.graded_config(_levitated())
    settle = gr.auto_settle(base, 10.0)
    assert 0.1 < settle < 0.15  # 9 / (zeta omega) of the 270 Hz mode, zeta ~ 0.04
    opts = gr.GradeOptions()
    baseline = gr.Baseline(base, gr.batch_runner)
    support = initial_support(base)
    for axis, freqs in (("xs", [30.0, 150.0, 269.93, 300.0, 2000.0, 8000.0]), ("xb", [477.98])):
        est = gr.measure(base, axis, freqs, opts, settle, gr.batch_runner, baseline, axis)
        ch = sens.CHANNELS.index(axis)
        pred = sens.predicted(base.plant, support, base.pid, est.frequency_hz, 0, SPEED, ch)
        rel = np.abs(est.gs - pred) / np.abs(pred)
        assert np.max(rel) < 1e-3, (axis, rel)
        assert np.max(est.distortion) < 1e-2
        peak, f_peak = sens.predicted_peak(base.plant, support, base.pid, 0, SPEED, ch, 10.0, 9500.0)
        j = int(np.argmax(np.abs(est.gs)))
        assert abs(est.gs[j]) == pytest.approx(peak, rel=2e-3) and abs(est.frequency_hz[j] - f_peak) < 1.0
        assert zones.sensitivity_zone(abs(est.gs[j])) == "D"  # the paper's PID: 8.1 (xb), 14.1 (xs)


# ------------------------------------------------------------------------------------------------ zones


def test_iso_14839_3_zone_boundaries() -> None:
    cases = [(1.0, "A"), (2.999, "A"), (3.0, "B"), (3.999, "B"), (4.0, "C"), (4.999, "C"), (5.0, "D"), (14.1, "D"),
             (math.inf, "D"), (math.nan, "D")]
    assert [zones.sensitivity_zone(v) for v, _ in cases] == [z for _, z in cases]
    assert [round(zones.db(v), 1) for _, v in zones.SENSITIVITY_LIMITS] == [9.5, 12.0, 14.0]


def test_iso_14839_2_zone_boundaries_and_clearances() -> None:
    cases = [(0.0, "A"), (0.2999, "A"), (0.3, "B"), (0.3999, "B"), (0.4, "C"), (0.4999, "C"), (0.5, "D"), (2.0, "D")]
    assert [zones.vibration_zone(v) for v, _ in cases] == [z for _, z in cases]
    flat = validate({}).flat
    assert zones.min_clearances(flat) == {"xb": 1.25e-4, "yb": 1.25e-4, "xs": 5e-4, "ys": 5e-4}  # catcher 125 µm
    wide = validate({"ntzcb.clearance": 6e-4, "ntzcb.magnet_gap": 8e-4}).flat
    assert zones.min_clearances(wide)["xb"] == 5e-4  # the air gap where the catcher's gap is larger
    y = np.zeros((10, 4))
    y[3] = [0.3 * 1.25e-4, -0.39 * 1.25e-4, 0.45 * 5e-4, -0.6 * 5e-4]
    grade = zones.vibration_grade(y, flat)
    assert [grade[c]["zone"] for c in sens.CHANNELS] == ["B", "B", "C", "D"]
    assert grade["ys"]["peak_um"] == pytest.approx(300.0) and grade["ys"]["cmin_um"] == pytest.approx(500.0)


def test_refinement_brackets_the_measured_and_the_predicted_peak() -> None:
    f = np.geomspace(10.0, 1000.0, 9)
    mag = np.array([1, 1, 2, 6, 3, 1, 1, 1, 1.0])
    assert gr.brackets(f, mag, f_predicted=float(f[3])) == [(f[2], f[4])]
    both = gr.brackets(f, mag, f_predicted=float(f[6]) * 1.01)  # the prediction elsewhere: refined there too
    assert both == [(f[2], f[4]), (f[5], f[7])]
    edge = gr.brackets(f, np.arange(9.0), f_predicted=float(f[8]))  # a maximum at the end: one spacing beyond
    assert edge[0][0] == pytest.approx(f[7]) and edge[0][1] == pytest.approx(f[8] ** 2 / f[7])
    assert gr.sweep_cycles(np.geomspace(10.0, 9500.0, 48), 20000.0, 8) == 8  # the coarse sweep: as asked
    fine = gr.sweep_cycles(np.linspace(4950.0, 4951.0, 11), 20000.0, 8)  # 0.1 Hz apart near 5 kHz: long windows
    assert fine >= 2 * 4951.0**2 / (20000.0 * 0.1) or fine == 4096


# ------------------------------------------------------------------------------------------------ command


def test_grade_command_writes_the_graded_table(tmp_path: Path) -> None:
    out = tmp_path / "g"
    assert cli_main(["grade", "levitated", "--set", f"rotor.speed_rpm={SPEED}", "--axes", "xs", "--points", "24",
                     "--out", str(out)]) == 0
    table = json.loads((out / "sensitivity.json").read_text())
    s = table["xs"]
    assert {"peak", "peak_frequency_hz", "zone", "predicted_peak", "predicted_peak_frequency_hz"} <= set(s)
    assert s["zone"] == "D" and s["peak"] == pytest.approx(s["predicted_peak"], rel=5e-3)
    assert abs(s["peak_frequency_hz"] - s["predicted_peak_frequency_hz"]) < 2.0 and s["sweeps"][0] == 24
    vib = json.loads((out / "vibration.json").read_text())["channels"]
    assert vib["xb"]["cmin_um"] == pytest.approx(125.0) and vib["xb"]["zone"] == "A" and vib["xb"]["peak_um"] > 0.1
    assert (out / "sensitivity.png").stat().st_size > 20_000
    md = (out / "summary.md").read_text()
    assert "| xs |" in md and "**D**" in md and "ISO 14839-2" in md


@pytest.mark.parametrize(("args", "fragment"), [
    (["--axes", "xa"], "--axes"), (["--f-max", "12000"], "Nyquist"), (["--frequencies", "10,x"], "--frequencies"),
    (["--set", "sim.initial_support=ntzcb", "--axes", "xb"], "active AMB axes"),
    (["--set", "sim.delay_samples=1"], "no sensitivity to measure"),  # the paper's PID with one sample of delay
])
def test_grade_refuses_bad_options(args: list[str], fragment: str, tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["grade", "levitated", "--out", str(tmp_path / "g"), *args]) == 2
    err = capsys.readouterr().err
    assert fragment in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "g").exists()


def test_a_loop_unstable_only_on_the_catcher_is_graded_with_a_note() -> None:
    """At 10 kHz the paper's PID levitates (stable) but its engaged-catcher loop is not: a run is refused, a grade
    (which never leaves the levitated loop) runs it with controller.force and says so."""
    notes: list[str] = []
    res = gr.grade("levitated", {"rotor.speed_rpm": SPEED, "controller.rate_hz": 10000.0},
                   gr.GradeOptions(axes=("xs",), frequencies=(270.0,)), Path("/nonexistent"), log=notes.append)
    assert res.cfg.controller.force and "ntzcb: UNSTABLE" in res.note and res.note in notes
    assert abs(res.axes["xs"].gs[0]) > 40.0  # 47.9 predicted at 10 kHz: a worse grade than at 20 kHz
    assert abs(res.axes["xs"].gs[0] - res.axes["xs"].predicted[0]) < 1e-3 * abs(res.axes["xs"].predicted[0])


@pytest.mark.timeout(600)
def test_ros_path_measures_what_the_batch_path_measures(tmp_path: Path, ros_domain: int) -> None:
    """One axis at three frequencies through the real nodes (separate processes, recorded): the same Gs, to the
    bit, as the batch path, with the excitation rebuilt from each bag's recorded configuration."""
    opts = gr.GradeOptions(axes=("xs",), frequencies=(270.0, 1000.0, 4000.0), settle=0.01)
    sets = {"rotor.speed_rpm": SPEED}
    ros = gr.grade("levitated", sets, gr.GradeOptions(**{**opts.__dict__, "path": "ros"}), tmp_path / "ros",
                   log=lambda _: None)
    batch = gr.grade("levitated", sets, opts, tmp_path / "batch", log=lambda _: None)
    assert np.array_equal(ros.axes["xs"].gs, batch.axes["xs"].gs)
    assert np.array_equal(ros.axes["xs"].f, batch.axes["xs"].f)
    assert abs(batch.axes["xs"].gs[0]) > 10.0  # near the 270 Hz peak: a real response, not the bare excitation
    params = run_config(tmp_path / "ros" / "bags" / "xs-sweep1")["parameters"]
    assert params["controller.excite_axis"] == "xs" and params["controller.excite_frequencies"] == [270.0, 1000.0,
                                                                                                     4000.0]
    assert ros.vibration == batch.vibration
    # the pure controller replay of an excited bag applies the recorded excitation: the same commands
    excited_bag = tmp_path / "ros" / "bags" / "xs-sweep1"
    replay_pure(excited_bag, tmp_path / "replay")
    d = diff_bags(excited_bag, tmp_path / "replay", ["/amb/command"], Tolerance(exact=True))
    assert not differs(d, ["/amb/command"]), d
    # the report grades the vibration of a bag the same way (ISO 14839-2), per window
    index = write_report(tmp_path / "ros" / "bags" / "baseline-1", tmp_path / "report", quiet=True, convergence=False)
    figs = json.loads((index.parent / "figures.json").read_text())
    y = read_bag(tmp_path / "ros" / "bags" / "baseline-1", with_states=False).sensors.y
    steady = figs["steady"]
    k0 = round(steady["t_from"] * 20000.0)
    assert steady["iso14839_2"] == zones.vibration_grade(y[k0:], params) and steady["iso14839_2"]["xb"]["zone"] == "A"
    assert "## Vibration grade (ISO 14839-2)" in (index.parent / "summary.md").read_text()
