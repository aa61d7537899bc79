"""What ``ntzcb-sil grade`` writes: sensitivity.json / .csv / .png, vibration.json, summary.md, and its table."""

from __future__ import annotations

import csv
import json
import shlex
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ntzcb_sil.analysis import sensitivity as sens
from ntzcb_sil.analysis import zones
from ntzcb_sil.studies.grade import NO_MODEL, GradeResult
from ntzcb_sim_node.core.loop import initial_support

ZONE_COLORS = {"A": "#d8f0d8", "B": "#f0f0c8", "C": "#f6e0c0", "D": "#f4cccc"}


def _dense_prediction(res: GradeResult, channel: int, f_lo: float, f_hi: float) -> tuple[np.ndarray, np.ndarray]:
    f = np.geomspace(f_lo, f_hi, 1500)
    cfg = res.cfg
    if res.law is None:  # a user's controller without a model of its law
        return f, np.full(len(f), np.nan)
    g = sens.predicted(cfg.plant, initial_support(cfg), res.law, f, cfg.sim.delay_samples,
                       cfg.plant.rotor.speed_rpm, channel)
    return f, np.abs(g)


def _num(v: float | None, fmt: str) -> str:
    """``v`` formatted, or ``-`` where there is no prediction (a user's controller without a model)."""
    return "-" if v is None else format(v, fmt)


def _law_text(res: GradeResult) -> str:
    """What controlled the loop: our PID's gains, or a user's controller command."""
    c, o = res.cfg, res.opts
    if o.controller:
        model = f"model {o.model}" if o.model else NO_MODEL
        return f"controller {shlex.join(o.controller)} ({model})"
    return f"kp {c.pid.kp:g}, kd {c.pid.kd:g} s"


def plot(res: GradeResult, path: Path) -> None:
    """Bode magnitude [dB] of every graded axis: measured points, the prediction, the ISO 14839-3 zones."""
    axes = list(res.axes)
    ncol = 2 if len(axes) > 1 else 1
    nrow = (len(axes) + ncol - 1) // ncol
    fig = Figure(figsize=(6.0 * ncol, 3.6 * nrow), layout="constrained")
    top = max(20.0, *(zones.db(float(np.max(np.abs(r.gs)))) + 3.0 for r in res.axes.values()))
    for i, name in enumerate(axes):
        r = res.axes[name]
        ax = fig.add_subplot(nrow, ncol, i + 1)
        lo_db = -15.0
        edges = [lo_db, *(zones.db(v) for _, v in zones.SENSITIVITY_LIMITS), top]
        for (zone, c), a, b in zip(ZONE_COLORS.items(), edges[:-1], edges[1:], strict=True):
            ax.axhspan(a, b, color=c, zorder=0)
            y_text = {"A": b - 1.0, "D": b - 1.0}.get(zone, 0.5 * (a + b))
            ax.text(r.f[-1] / 1.08, y_text, f"zone {zone}", fontsize=7, color="0.3", ha="right",
                    va="top" if zone in "AD" else "center")
        for _, v in zones.SENSITIVITY_LIMITS:
            ax.axhline(zones.db(v), color="0.5", lw=0.6, ls="--", zorder=1)
        fp, gp = _dense_prediction(res, sens.CHANNELS.index(name), float(r.f[0]), float(r.f[-1]))
        ax.semilogx(fp, 20 * np.log10(gp), color="tab:blue", lw=1.0, label="linear prediction", zorder=2)
        ax.semilogx(r.f, 20 * np.log10(np.abs(r.gs)), "o", ms=3, mfc="none", color="tab:red",
                    label=f"measured ({res.opts.path} path)", zorder=3)
        s = r.summary()
        ax.plot([s["peak_frequency_hz"]], [s["peak_db"]], "v", color="k", ms=6, zorder=4)
        ax.set_title(f"{name}: peak |Gs| {s['peak']:.2f} ({s['peak_db']:.1f} dB) at {s['peak_frequency_hz']:.1f} Hz, "
                     f"zone {s['zone']}", fontsize=9)
        ax.set_xlim(r.f[0], r.f[-1])
        ax.set_ylim(lo_db, top)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("|Gs| [dB]")
        ax.grid(True, which="both", lw=0.3, color="0.8")
        ax.legend(fontsize=7, loc="upper left")
    cfg = res.cfg
    fig.suptitle(f"Input sensitivity (ISO 14839-3), {res.scenario}: {cfg.pid.rate_hz:g} Hz, delay "
                 f"{cfg.sim.delay_samples}, {cfg.plant.rotor.speed_rpm:g} rpm, {_law_text(res)}", fontsize=10)
    fig.savefig(path, dpi=110)


def _settings(res: GradeResult, argv: list[str]) -> dict[str, Any]:
    c, o = res.cfg, res.opts
    return {"scenario": res.scenario, "command": "ntzcb-sil " + shlex.join(argv), "path": o.path,
            "rate_hz": c.pid.rate_hz, "delay_samples": c.sim.delay_samples, "speed_rpm": c.plant.rotor.speed_rpm,
            "gains": {"kp": c.pid.kp, "ki": c.pid.ki, "kd": c.pid.kd, "tau_d": c.pid.tau_d},
            "amplitude_m": o.amplitude, "settle_s": res.settle, "cycles": o.cycles, "window_s": o.window,
            "f_min_hz": o.f_min, "wall_s": res.wall_s, "baseline_samples": res.baseline_samples, "note": res.note,
            "controller": shlex.join(o.controller) if o.controller else "ours", "excite_at": o.excite_at,
            "controller_model": o.model or None}


def write(res: GradeResult, out: Path, argv: list[str]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    table = res.table()
    (out / "sensitivity.json").write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    vib = {"window_s": list(res.vibration_window), "channels": res.vibration}
    (out / "vibration.json").write_text(json.dumps(vib, indent=1, sort_keys=True) + "\n")
    (out / "settings.json").write_text(json.dumps(_settings(res, argv), indent=1, sort_keys=True) + "\n")
    with (out / "sensitivity.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["axis", "frequency_hz", "gs_abs", "gs_phase_deg", "predicted_abs", "predicted_phase_deg",
                    "relative_deviation", "distortion"])
        for name, r in res.axes.items():
            for f, g, p, d in zip(r.f, r.gs, r.predicted, r.distortion, strict=True):
                w.writerow([name, f"{f:.6f}", f"{abs(g):.6f}", f"{np.degrees(np.angle(g)):.3f}", f"{abs(p):.6f}",
                            f"{np.degrees(np.angle(p)):.3f}", f"{abs(g - p) / abs(p):.3e}", f"{d:.3e}"])
    plot(res, out / "sensitivity.png")
    (out / "summary.md").write_text(markdown(res, argv))


def markdown(res: GradeResult, argv: list[str]) -> str:
    st = _settings(res, argv)
    g = st["gains"]
    lines = [f"# Grade of {res.scenario}", "",
             f"`{st['command']}`  ", f"{st['rate_hz']:g} Hz, delay {st['delay_samples']} samples, "
             f"{st['speed_rpm']:g} rpm, " + (f"{_law_text(res)}, the excitation summed in the plant"
                                             if res.opts.controller else
                                             f"PID kp {g['kp']:g}, ki {g['ki']:g} 1/s, kd {g['kd']:g} s, tau_d "
                                             f"{g['tau_d']:g} s") + f"; {res.opts.path} path, {res.wall_s:.0f} s", "",
             *([res.note.removeprefix("note: ").capitalize(), ""] if res.note else []),
             "## Input sensitivity (ISO 14839-3)", "",
             f"Stepped sine of {st['amplitude_m'] * 1e6:g} µm on each axis's sensor input, the other loops closed; "
             f"{st['settle_s']:.3f} s settling per step, then a whole number of periods (at least {st['cycles']}, "
             f"at least {st['window_s'] * 1e3:g} ms); Gs = 1 + (Y - Y0)/E per step (one DFT bin; Y0 the run "
             "without excitation). Zones on the peak |Gs|: A < 3 (9.5 dB), B < 4 (12 dB), C < 5 (14 dB), D above.",
             "", "| axis | peak \\|Gs\\| | dB | at [Hz] | zone | predicted peak | at [Hz] | deviation at the peak |"
             " max deviation | points |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name, s in res.table().items():
        lines.append(f"| {name} | {s['peak']:.3f} | {s['peak_db']:.1f} | {s['peak_frequency_hz']:.2f} | "
                     f"**{s['zone']}** | {_num(s['predicted_peak'], '.3f')} | "
                     f"{_num(s['predicted_peak_frequency_hz'], '.2f')} | {_num(s['peak_relative_deviation'], '.1e')} | "
                     f"{_num(s['max_relative_deviation'], '.1e')} | {s['points']} |")
    if res.law is None:
        lines += ["", f"Predicted: none ({NO_MODEL}; `--controller-model FILE` gives one)."]
    lines += ["", "Zone meaning: " + "; ".join(f"{z}: {m}" for z, m in zones.ZONE_MEANING.items()) + ".", "",
              "![sensitivity](sensitivity.png)", "", "## Vibration (ISO 14839-2)", "",
              f"Peak |displacement| at each sensor over {res.vibration_window[0]:g}-{res.vibration_window[1]:g} s "
              "of the run without excitation, against the minimum clearance Cmin of its end (left: the smaller "
              "of the AMB air gap and the catcher clearance; right: the AMB air gap). Zones: A < 0.3 Cmin, "
              "B < 0.4, C < 0.5, D above.", "", "| sensor | peak [µm] | Cmin [µm] | peak / Cmin | zone |",
              "|---|---|---|---|---|"]
    for ch, v in res.vibration.items():
        lines.append(f"| {ch} | {v['peak_um']:.3f} | {v['cmin_um']:.0f} | {v['ratio']:.4f} | **{v['zone']}** |")
    return "\n".join(lines) + "\n"


def print_table(res: GradeResult) -> None:
    print("  axis  peak|Gs|    dB  at [Hz]  zone  predicted  at [Hz]  deviation")
    for name, s in res.table().items():
        print(f"  {name:4s} {s['peak']:9.4f} {s['peak_db']:5.1f} {s['peak_frequency_hz']:8.2f}  {s['zone']:4s} "
              f"{_num(s['predicted_peak'], '10.4f'):>10s} {_num(s['predicted_peak_frequency_hz'], '8.2f'):>8s}  "
              f"{_num(s['peak_relative_deviation'], '.1e')}")
    if res.law is None:
        print(f"  predicted: none ({NO_MODEL})")
    print("  vibration (ISO 14839-2): " + ", ".join(
        f"{ch} {v['peak_um']:.2f} µm / {v['cmin_um']:.0f} µm = {v['ratio']:.3f} ({v['zone']})"
        for ch, v in res.vibration.items()))
