"""Design of the example controller (PID + lead, 5 kHz) on the project's linear sampled-data model.

    .venv/bin/python examples/lead_pid/design.py            # optimise from the documented start, write law.json
    .venv/bin/python examples/lead_pid/design.py --check    # only evaluate the law in law.json

The law is :mod:`lead_pid_law` (PID + Tustin lead, the same on every axis). Its linear state space
(``AxisLaw.state_space``) closes the plant's linear model in
:func:`amb_controller_node.core.closed_loop.input_sensitivity` / ``growth_rates`` (ZOH plant, the law at
5 kHz, ``sim.delay_samples`` extra samples), for both supports: levitated (both AMBs) and the left end on the
engaged NTZCB (right AMB alone, after a left-AMB failure), at 10,000 rpm. The objective is the largest peak
|Gs| over the active axes of both supports with one sample of computation delay, and 1.5 times that without
delay (so that the delay-free loop, the lockstep default, is zone A when the delayed one is zone B), with
every mode decaying (growth <= 0.5 1/s: the engaged pedestal mode is as marginal as with the paper's PID);
Nelder-Mead on the logarithms of (kp, ki, kd, tau_d, lead zero, lead pole), with tau_d >= T / (2 pi) (the
derivative filter's corner at most at the sample rate) and the lead pole at most 0.9 fs.

Writes ``law.json`` (the law's parameters, read by the controller) and ``model.json`` (the per-axis discrete
state space, for ``ntzcb-sil grade --controller-model``: the prediction beside the measurement), and prints the
predicted peaks. The offsets (gravity feed-forward) are the plant's bias currents of the levitated static state
(``ntzcb_sim_node.core.statics.bias_currents``): the paper's rotor; the integral action removes what they miss.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import scipy.optimize as so

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from lead_pid_law import AxisLaw, LawParams  # noqa: E402

from amb_controller_node.core.closed_loop import DiscreteLaw, growth_rates, input_sensitivity  # noqa: E402
from ntzcb_sil.run.config import validate  # noqa: E402
from ntzcb_sim_node.core.state import Support  # noqa: E402
from ntzcb_sim_node.core.statics import bias_currents  # noqa: E402

RATE_HZ = 5000.0
SPEED_RPM = 10000.0
START = (1.0, 67.0, 5.3e-4, 7.1e-5, 946.0, 2400.0)  # kp, ki [1/s], kd [s], tau_d [s], lead zero, pole [Hz]
DELAY_WEIGHT = 1.5  # the delay-free loop's peak counts 1.5 times
GROWTH_LIMIT = 0.5  # [1/s]
SUPPORTS = {"levitated": (Support.levitated(), (0, 1, 2, 3)), "ntzcb": (Support.ntzcb(), (2, 3))}
AXES = ("xb", "yb", "xs", "ys")


def law_of(x: tuple[float, ...] | np.ndarray, offsets: list[float]) -> LawParams:
    kp, ki, kd, tau_d, fz, fp = (float(v) for v in x)
    return LawParams(kp=kp, ki=ki, kd=kd, tau_d=tau_d, lead_zero_hz=fz, lead_pole_hz=fp, rate_hz=RATE_HZ,
                     offsets=offsets)


def discrete(p: LawParams) -> DiscreteLaw:
    return DiscreteLaw(*AxisLaw(p).state_space(), rate_hz=p.rate_hz)


def evaluate(p: LawParams, delay: int, grid: np.ndarray) -> dict[str, tuple[float, dict[str, float]]]:
    """Per support: the largest growth rate [1/s] and the peak |Gs| of each active axis on ``grid`` [Hz]."""
    plant = validate({}).plant
    law = discrete(p)
    out = {}
    for name, (support, channels) in SUPPORTS.items():
        g = float(np.max(growth_rates(plant, support, law, delay, SPEED_RPM).real))
        gs = input_sensitivity(plant, support, law, grid, delay, SPEED_RPM)
        out[name] = (g, {AXES[c]: float(np.max(np.abs(gs[:, c, c]))) for c in channels})
    return out


def cost(u: np.ndarray, grid: np.ndarray, offsets: list[float]) -> float:
    x = np.exp(u)
    if x[3] < 1.0 / (2.0 * math.pi * RATE_HZ) or x[5] > 0.9 * RATE_HZ or x[4] > x[5]:
        return 1e9
    total = 0.0
    for delay, weight in ((1, 1.0), (0, DELAY_WEIGHT)):
        for g, peaks in evaluate(law_of(x, offsets), delay, grid).values():
            if g > GROWTH_LIMIT:
                return 100.0 + g
            total = max(total, weight * max(peaks.values()))
    return total


def report(p: LawParams) -> None:
    grid = np.geomspace(1.0, 0.999 * RATE_HZ / 2, 20000)
    print(f"law: kp {p.kp:.4g}, ki {p.ki:.4g} 1/s, kd {p.kd:.4g} s, tau_d {p.tau_d:.4g} s, lead "
          f"{p.lead_zero_hz:.4g}/{p.lead_pole_hz:.4g} Hz at {p.rate_hz:g} Hz; offsets {p.offsets} A")
    hf = abs(AxisLaw(p).frequency_response(0.4999 * p.rate_hz)) / p.gain
    print(f"high-frequency gain at Nyquist |K|/gain = {hf:.3g} (the paper's PID: kp + kd/tau_d = 12.3)")
    for delay in (0, 1):
        for name, (g, peaks) in evaluate(p, delay, grid).items():
            axes = ", ".join(f"{a} {v:.3f}" for a, v in peaks.items())
            print(f"  delay {delay}, {name}: largest growth rate {g:+.3g} 1/s; predicted peak |Gs|: {axes}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="evaluate law.json only")
    ap.add_argument("--maxiter", type=int, default=300)
    args = ap.parse_args(argv)
    if args.check:
        report(LawParams.from_dict(json.loads((HERE / "law.json").read_text())))
        return 0
    plant = validate({}).plant
    offsets = [float(v) for v in bias_currents(plant, Support.levitated())]
    grid = np.geomspace(1.0, 0.95 * RATE_HZ / 2, 1500)
    res = so.minimize(cost, np.log(START), args=(grid, offsets), method="Nelder-Mead",
                      options={"maxiter": args.maxiter, "xatol": 1e-3, "fatol": 1e-4})
    p = law_of(tuple(float(f"{v:.4g}") for v in np.exp(res.x)), offsets)  # 4 significant digits
    (HERE / "law.json").write_text(json.dumps(p.to_dict(), indent=1) + "\n")
    ad, bd, cd, dd = AxisLaw(p).state_space()
    model = {"rate_hz": p.rate_hz, "ad": ad.tolist(), "bd": bd.tolist(), "cd": cd.tolist(), "dd": dd.tolist(),
             "what": "per-axis discrete law i = K(z) v of examples/lead_pid (lead_pid_law.AxisLaw.state_space)"}
    (HERE / "model.json").write_text(json.dumps(model, indent=1) + "\n")
    print(f"cost {res.fun:.4f} after {res.nit} iterations; wrote {HERE / 'law.json'} and {HERE / 'model.json'}")
    report(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
