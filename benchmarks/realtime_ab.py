"""Realtime pacing side by side, in-process: the pacer as it is against the rule before it, in one process.

Variants, each an in-process ``realtime`` run without a bag (``run_graph``; the plant, controller and
injector composed in this process):

* ``spin``: the plant as it is (core/pacing.py: sleep to ``sim.spin_margin`` before the deadline, spin the
  rest; the intra-process bus drains ``graph.REALTIME_DRAIN`` (0.25 s) per executor callback);
* ``spin_batch``: the same with the bus's old drain (one batch of 256 messages per callback);
* ``sleep``: the rule before the pacer (``time.sleep`` to the deadline, no spin), and the old drain.

All three count lateness and overruns the same way (the pacer's histogram; an overrun is a release more than
a tenth of a period late). The runs alternate in a shuffled order, ``--pairs`` rounds; the 1-minute load
average is printed with each run (the figures move with the machine's load: another process on the core
preempts the spin for milliseconds, and every period of such a hole is late).

    .venv/bin/python benchmarks/realtime_ab.py --scenario paper_ntzcb --pairs 3
    .venv/bin/python benchmarks/realtime_ab.py --noise   # the machine's own interruptions of a bare spin

``--noise`` spins on ``time.perf_counter`` for a second, nothing else, and counts the interruptions
longer than 3 µs (their number, median and p90 length, spacing): what no pacing can hide, the floor under
the overruns of a loop whose slack per period is shorter than them.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import random
import statistics
import time
from typing import Any

from ntzcb_sil.run import graph
from ntzcb_sil.run import scenario as scen
from ntzcb_sim_node.core import pacing

SPIN_WAIT = pacing.Pacer.wait


def _sleep_wait(self: pacing.Pacer, k: int) -> float:
    """The rule before the pacer: sleep to the deadline when ahead, else go at once."""
    deadline = self.t0 + k * self.dt
    ahead = deadline - self.clock()
    if ahead > 0:
        time.sleep(ahead)
    late = max(self.clock() - deadline, 0.0)
    self.lateness.add(late)
    if late > self.overrun:
        self.overruns += 1
    return late


def run(variant: str, scenario: str, duration: float, sets: dict[str, Any]) -> dict[str, Any]:
    pacing.Pacer.wait = _sleep_wait if variant == "sleep" else SPIN_WAIT  # type: ignore[method-assign]
    drain = graph.REALTIME_DRAIN
    graph.REALTIME_DRAIN = drain if variant == "spin" else None  # type: ignore[assignment]
    try:
        cfg = scen.resolve(scen.load(scenario), {"sim.time_mode": "realtime", **sets}, duration)
        load = os.getloadavg()[0]
        res = graph.run_graph(cfg, "realtime-ab", None, in_process=True, wall_timeout=600, quiet=True)
    finally:
        pacing.Pacer.wait = SPIN_WAIT  # type: ignore[method-assign]
        graph.REALTIME_DRAIN = drain
    s = res.summary
    return {"variant": variant, "real_time_factor": s["real_time_factor"], "overruns": s["overruns"],
            "periods": s["periods"], "overrun_pct": 100.0 * s["overruns"] / s["periods"],
            "lateness_us": s["lateness_us"], "command_age_us": s["command_age_us"],
            "load_average_1min": [load, os.getloadavg()[0]], "problems": res.problems}


def noise(seconds: float = 1.0, floor: float = 3e-6) -> dict[str, Any]:
    """Interruptions of a bare spin loop longer than ``floor`` [s] over ``seconds`` of wall time."""
    pc = time.perf_counter
    gaps: list[tuple[float, float]] = []
    last = pc()
    end = last + seconds
    while last < end:
        now = pc()
        if now - last > floor:
            gaps.append((now, now - last))
        last = now
    lengths = sorted(g for _, g in gaps)
    spacing = sorted(b[0] - a[0] for a, b in itertools.pairwise(gaps))

    def q(v: list[float], p: float) -> float:
        return v[min(len(v) - 1, int(p * len(v)))] * 1e6 if v else 0.0
    return {"interruptions_per_s": len(gaps) / seconds, "median_us": q(lengths, 0.5), "p90_us": q(lengths, 0.9),
            "max_us": q(lengths, 1.0), "lost_fraction": sum(lengths) / seconds, "spacing_median_us": q(spacing, 0.5),
            "load_average_1min": os.getloadavg()[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="paper_ntzcb")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated seconds per run")
    ap.add_argument("--pairs", type=int, default=3, help="rounds (each runs every variant once)")
    ap.add_argument("--variants", default="spin,spin_batch,sleep")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE (JSON value)")
    ap.add_argument("--out", default=None, help="JSON file for the runs")
    ap.add_argument("--noise", action="store_true", help="only the bare spin loop's interruptions (see above)")
    args = ap.parse_args()
    if args.noise:
        print(json.dumps(noise(), indent=1))
        return
    sets: dict[str, Any] = {"rotor.speed_rpm": 30000.0} if args.scenario == "paper_ntzcb" else {}
    for kv in args.sets:
        k, v = kv.split("=", 1)
        sets[k] = json.loads(v)
    variants = args.variants.split(",")
    rng = random.Random(1)
    runs: list[dict[str, Any]] = []
    for _ in range(args.pairs):
        order = variants[:]
        rng.shuffle(order)
        for v in order:
            r = run(v, args.scenario, args.duration, sets)
            runs.append(r)
            late = r["lateness_us"]
            print(f"{v:10s} RTF {r['real_time_factor']:.3f}  overruns {r['overruns']:6d} of {r['periods']} "
                  f"({r['overrun_pct']:5.2f} %)  lateness p50/p99/max {late['p50']:.1f}/{late['p99']:.1f}/"
                  f"{late['max']:.1f} µs  load {r['load_average_1min'][0]:.2f}", flush=True)
    for v in variants:
        mine = [r for r in runs if r["variant"] == v]
        print(f"{v:10s} median overruns {statistics.median(r['overrun_pct'] for r in mine):.2f} % "
              f"(min {min(r['overrun_pct'] for r in mine):.2f}, max {max(r['overrun_pct'] for r in mine):.2f})")
    if args.out:
        with open(args.out, "w") as f:
            json.dump(runs, f, indent=2)


if __name__ == "__main__":
    main()
