"""``ntzcb-sil bench``: every performance figure of the loop, side by side in one run, to a JSON file.

1. ping-pong ceiling (our message sizes, executor and QoS), in-process and cross-process;
2. closed loop (lockstep ``paper_ntzcb`` at 30 krpm, 20 kHz): real-time factor in-process (intra-process
   bus, and over DDS) and cross-process, and the ratio to the DDS ceiling of (1) (steps per second / round
   trips per second; the intra-process bus bypasses DDS, so its ratio can exceed 1);
3. plant core alone vs scipy ``solve_ivp`` Radau (``benchmarks/bench_core.py``);
4. recorder overhead (closed loop in-process and cross-process, with and without a bag);
5. free-running mode: period jitter p50/p99/max and overruns at the nominal rate and at a lower rate;
6. real time (``sim.time_mode=realtime``, :data:`REALTIME`): per variant the real-time factor, the overruns
   (count and share of the periods), the lateness of each period's release p50/p99/max and the command age
   (sample published to its command received) p50/p99/max, with the 1-minute load average before and after
   (the figure moves with the machine's load: the pacer spins, other processes preempt it). In-process
   20 kHz (``paper_ntzcb``, and ``amb_failure`` whose catch costs more than real time), cross-process 20 kHz
   (the paper's PID) and 5 kHz (``retuned_pid``: the paper's PID is unstable at 5 kHz), and a user's
   controller at 5 kHz (``--realtime-controller``; by default the example controller in ``examples/`` if
   present). ``--only realtime --realtime-duration 0.2`` is a quick run of this figure alone.

The machines are noisy (a 2-core VM: the same run moves by 10-20 % from one repetition to the next, and
drifts over a minute), so the figures of (1), (2) and (4) are measured in *rounds*: each round runs every
variant, in a shuffled order (the runs with and without a bag alternated, several of each:
``PAIR_PATTERN``), and every ratio (loop / ceiling, with / without a bag) is taken inside one round.
Each figure is the median over ``--reps`` rounds, with min and max; the ratios are medians of the
per-round ratios. Absolute numbers move with the machine's load; the ratios are what to compare.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ntzcb_sil.run import scenario as scen

ROOT = Path(__file__).resolve().parents[2]


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values), "n": len(values)}


def _loop_steps_per_s(duration: float, in_process: bool, bag: bool, sets: dict[str, Any] | None = None,
                      intra: bool = True) -> float:
    from ntzcb_sil.run.graph import run_graph

    cfg = scen.resolve(scen.load("paper_ntzcb"), {"rotor.speed_rpm": 30000.0, **(sets or {})}, duration)
    with tempfile.TemporaryDirectory() as d:
        res = run_graph(cfg, "bench", Path(d) / "bag" if bag else None, in_process=in_process, wall_timeout=600,
                        intra=intra, quiet=True)
    if not res.ok:
        raise RuntimeError(f"bench run failed: {res.problems}")
    return float(res.summary["steps"]) / float(res.summary["wall_time"])


def _free(duration: float, rate_hz: float) -> dict[str, Any]:
    from ntzcb_sil.run.graph import run_graph

    sets: dict[str, Any] = {"sim.time_mode": "free", "controller.rate_hz": rate_hz}
    if rate_hz < 20000.0:
        # The loop is unstable below ~20 kHz (engaged): for this timer figure only, start at rest with no
        # unbalance and no touchdown/penetration stop, and keep the run short (0.08 s).
        sets.update({"controller.force": True, "rotor.unbalance": 0.0, "amb.air_gap": 1.0,
                     "ntzcb.max_penetration": 1.0})
        duration = min(duration * 20.0, 0.08)
    cfg = scen.resolve(scen.load("paper_ntzcb"), sets, duration)
    for _attempt in range(3):  # a run whose end report did not arrive (a peer lost under load) is repeated
        res = run_graph(cfg, "bench", None, in_process=False, wall_timeout=600, quiet=True)
        if res.summary:
            break
    s = res.summary
    if not s:
        raise RuntimeError(f"free-running bench at {rate_hz:g} Hz failed: {res.problems}")
    return {"problems": res.problems, "rate_hz": rate_hz, "steps": s.get("steps"),
            "sustained_steps_per_s": s["steps"] / s["wall_time"],
            "period_jitter_us": s.get("period_jitter_us"), "overruns": s.get("overruns"),
            "command_age_samples": s.get("command_age_samples"), "stopped": s.get("stopped")}


@dataclass(frozen=True)
class RealtimeVariant:
    """One run of the real-time figure: ``scenario`` at ``rate_hz`` in realtime mode."""

    name: str
    scenario: str
    rate_hz: float
    in_process: bool
    bag: bool = False
    sets: tuple[tuple[str, Any], ...] = ()
    controller: tuple[str, ...] | None = None  # a user's controller argv (cross-process), None: ours


PAPER_30K = (("rotor.speed_rpm", 30000.0),)  # the closed-loop figure's case (engaged NTZCB, 30 krpm)
REALTIME = (
    RealtimeVariant("in_process_20kHz", "paper_ntzcb", 20000.0, True, sets=PAPER_30K),
    RealtimeVariant("in_process_20kHz_bag", "paper_ntzcb", 20000.0, True, bag=True, sets=PAPER_30K),
    RealtimeVariant("in_process_20kHz_amb_failure", "amb_failure", 20000.0, True),
    RealtimeVariant("cross_process_20kHz", "paper_ntzcb", 20000.0, False, sets=PAPER_30K),
    RealtimeVariant("cross_process_5kHz", "retuned_pid", 5000.0, False),
)
EXAMPLE_CONTROLLER = ROOT / "examples" / "lead_pid" / "lead_pid_controller.py"


def realtime_variants(controller: Sequence[str] | None = None) -> tuple[RealtimeVariant, ...]:
    """:data:`REALTIME`, plus ``controller`` (argv; default: the example controller if it exists) at 5 kHz
    cross-process on ``levitated`` (10 krpm: ``retuned_pid``'s case; the example's own command)."""
    if controller is None and EXAMPLE_CONTROLLER.is_file():
        controller = [sys.executable, str(EXAMPLE_CONTROLLER)]
    if not controller:
        return REALTIME
    return (*REALTIME, RealtimeVariant("cross_process_5kHz_controller", "levitated", 5000.0, False,
                                       controller=tuple(controller)))


def _realtime(v: RealtimeVariant, duration: float) -> dict[str, Any]:
    """One realtime run; its pacing figures from the plant's summary (docs/performance.md, "Real time")."""
    from ntzcb_sil.run.graph import run_graph

    sets = {"sim.time_mode": "realtime", "controller.rate_hz": v.rate_hz, **dict(v.sets)}
    cfg = scen.resolve(scen.load(v.scenario), sets, duration)
    extra: dict[str, Any] = {"controller": list(v.controller)} if v.controller else {}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        res = run_graph(cfg, "bench", Path(d) / "bag" if v.bag else None, in_process=v.in_process,
                        wall_timeout=600, quiet=True, **extra)
    s = res.summary
    if not s or "lateness_us" not in s:
        raise RuntimeError(f"realtime bench run {v.name} failed: {res.problems}")
    periods = int(s["periods"])
    return {"name": v.name, "scenario": v.scenario, "rate_hz": v.rate_hz, "in_process": v.in_process,
            "bag": v.bag, "controller": shlex.join(v.controller) if v.controller else "ours",
            "sim_time": s["sim_time"], "steps": s["steps"], "real_time_factor": s["real_time_factor"],
            "periods": periods, "overruns": s["overruns"],
            "overrun_pct": 100.0 * s["overruns"] / periods if periods else 0.0, "overrun_us": s["overrun_us"],
            "lateness_us": s["lateness_us"], "late_from": s.get("late_from"), "command_age_us": s.get("command_age_us"),
            "load_average_1min": [load, os.getloadavg()[0]], "stopped": s.get("stopped"),
            "problems": res.problems}


def realtime_figure(duration: float, controller: Sequence[str] | None = None,
                    only: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The real-time figure: every variant of :func:`realtime_variants` (or those named in ``only``) once,
    ``duration`` simulated seconds each, in order."""
    return [_realtime(v, duration) for v in realtime_variants(controller) if only is None or v.name in only]


def _core(reps: int) -> dict[str, Any]:
    runs = []
    for _ in range(reps):
        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "core.json"
            subprocess.run([sys.executable, str(ROOT / "benchmarks" / "bench_core.py"), str(out)], check=True,
                           capture_output=True, timeout=900)
            runs.append(json.loads(out.read_text()))
    return {"runs": runs}


# The variants of one round: name -> what it measures.
ROUND = ("pingpong_in_process", "pingpong_cross_process", "loop_in_process", "loop_in_process_bag",
         "loop_in_process_dds", "loop_cross_process", "loop_cross_process_bag")
# A run with a bag and one without, alternated (A B B A ...) inside a round: the round's figure for each is
# the median of its runs. The recorder's cost is a few per cent, below the run-to-run noise of one pair.
PAIR_PATTERN = {"in_process": "ABBAAB", "cross_process": "ABBA"}


def _round(rng: random.Random, n_pingpong: int, duration: float) -> dict[str, float]:
    """Every variant, in a shuffled order of blocks. Cross-process loops run ``duration``, in-process ones
    4x as long (they are ~8x faster: comparable wall time, so the same exposure to the machine's noise)."""
    from ntzcb_sil.bench.pingpong import ping_pong

    out: dict[str, float] = {}

    def single(name: str, fn: Callable[[], float]) -> Callable[[], None]:
        def run() -> None:
            out[name] = fn()
        return run

    def pair(where: str) -> Callable[[], None]:
        inproc = where == "in_process"
        dur = duration * 4 if inproc else duration

        def run() -> None:
            got: dict[bool, list[float]] = {False: [], True: []}
            for letter in PAIR_PATTERN[where]:
                got[letter == "B"].append(_loop_steps_per_s(dur, inproc, letter == "B"))
            out[f"loop_{where}"] = statistics.median(got[False])
            out[f"loop_{where}_bag"] = statistics.median(got[True])
        return run

    blocks = [single("pingpong_in_process", lambda: ping_pong(n_pingpong * 4, True)),
              single("pingpong_cross_process", lambda: ping_pong(n_pingpong, False)),
              single("loop_in_process_dds", lambda: _loop_steps_per_s(duration * 4, True, False, intra=False)),
              pair("in_process"), pair("cross_process")]
    rng.shuffle(blocks)
    for block in blocks:
        block()
    return {name: out[name] for name in ROUND}


def run_bench(reps: int, n_pingpong: int, duration: float, free_duration: float, seed: int = 1,
              realtime_duration: float = 1.0, realtime_controller: Sequence[str] | None = None,
              only_realtime: bool = False) -> dict[str, Any]:
    """Every figure (module docstring); ``only_realtime``: figure 6 alone."""
    t0 = time.monotonic()
    if only_realtime:
        return {"machine": {"python": sys.version.split()[0]},
                "realtime": realtime_figure(realtime_duration, realtime_controller),
                "bench_wall_s": time.monotonic() - t0}
    out: dict[str, Any] = {"machine": {"python": sys.version.split()[0]}, "reps": reps,
                           "protocol": "rounds of every variant in shuffled order; ratios within a round"}
    rng = random.Random(seed)
    rounds = [_round(rng, n_pingpong, duration) for _ in range(reps)]
    out["rounds"] = rounds

    def col(name: str) -> list[float]:
        return [r[name] for r in rounds]

    def ratio(a: str, b: str) -> dict[str, float]:
        return _stats([r[a] / r[b] for r in rounds])

    out["pingpong_round_trips_per_s"] = {"in_process": _stats(col("pingpong_in_process")),
                                         "cross_process": _stats(col("pingpong_cross_process"))}
    rate = 20000.0
    loop: dict[str, Any] = {}
    # in_process: composed nodes over the intra-process bus (the default of --in-process; no DDS in the loop);
    # in_process_dds: composed nodes over DDS; cross_process: separate processes (the default of run).
    for name, ceiling in (("in_process", "in_process"), ("in_process_dds", "in_process"),
                          ("cross_process", "cross_process")):
        sps = _stats(col(f"loop_{name}"))
        loop[name] = {"steps_per_s": sps, "real_time_factor": sps["median"] / rate,
                      "ratio_to_pingpong_ceiling": ratio(f"loop_{name}", f"pingpong_{ceiling}")}
    out["closed_loop_20kHz"] = loop
    out["plant_core"] = _core(1 if reps < 3 else 2)
    overhead: dict[str, Any] = {}
    for name in ("in_process", "cross_process"):
        cost = _stats([1.0 - r[f"loop_{name}_bag"] / r[f"loop_{name}"] for r in rounds])
        overhead[name] = {"steps_per_s_without": _stats(col(f"loop_{name}")),
                          "steps_per_s_with_recording": _stats(col(f"loop_{name}_bag")),
                          "overhead_fraction": cost}
    out["recorder_overhead"] = overhead
    out["free_running"] = [_free(free_duration, 20000.0), _free(free_duration, 2000.0)]
    out["realtime"] = realtime_figure(realtime_duration, realtime_controller)
    out["bench_wall_s"] = time.monotonic() - t0
    return out


def realtime_line(f: dict[str, Any]) -> str:
    """One variant of the real-time figure, as printed."""
    late, age = f["lateness_us"], f.get("command_age_us") or {}
    text = (f"realtime {f['name']} ({f['scenario']}, {f['rate_hz']:.0f} Hz, controller {f['controller']}): "
            f"RTF {f['real_time_factor']:.3f}, overruns {f['overruns']} of {f['periods']} "
            f"({f['overrun_pct']:.2f} %, > {f['overrun_us']:.0f} µs late; {(f.get('late_from') or {}).get('1 dt')} "
            f"a period or more), lateness p50/p99/max "
            f"{late['p50']:.1f}/{late['p99']:.1f}/{late['max']:.1f} µs")
    if age:
        text += f", command age p50/p99 {age['p50']:.1f}/{age['p99']:.1f} µs"
    return text + f"; load {f['load_average_1min'][0]:.2f}-{f['load_average_1min'][1]:.2f}"


def _print(r: dict[str, Any]) -> None:
    if "pingpong_round_trips_per_s" not in r:  # --only realtime
        for f in r["realtime"]:
            print(realtime_line(f))
        return
    pp = r["pingpong_round_trips_per_s"]
    print(f"ping-pong ceiling: in-process {pp['in_process']['median']:.0f}/s, "
          f"cross-process {pp['cross_process']['median']:.0f}/s")
    for name, v in r["closed_loop_20kHz"].items():
        rc = v["ratio_to_pingpong_ceiling"]
        print(f"closed loop {name}: {v['steps_per_s']['median']:.0f} steps/s, RTF {v['real_time_factor']:.3f}, "
              f"{100 * rc['median']:.0f}% of the ceiling ({100 * rc['min']:.0f}-{100 * rc['max']:.0f}% over rounds)")
    for run in r["plant_core"]["runs"][:1]:
        print(f"plant core: {json.dumps(run)[:300]}")
    for name, ro in r["recorder_overhead"].items():
        of = ro["overhead_fraction"]
        print(f"recorder overhead ({name}): {100 * of['median']:.1f}% ({100 * of['min']:.1f} to "
              f"{100 * of['max']:.1f}% over rounds)")
    for f in r["free_running"]:
        print(f"free-running at {f['rate_hz']:.0f} Hz: sustained {f['sustained_steps_per_s']:.0f} steps/s, "
              f"jitter {f['period_jitter_us']}, overruns {f['overruns']}")
    for f in r.get("realtime", []):
        print(realtime_line(f))


def cmd_bench(args: argparse.Namespace) -> int:
    from ntzcb_sil.run.domains import process_domain

    # every graph of the bench (ping-pong, closed loops) in one domain no other run uses (or the one given)
    with process_domain(getattr(args, "domain", None)) as domain:
        print(f"bench: {domain.describe()}")
        controller = shlex.split(args.realtime_controller) if getattr(args, "realtime_controller", None) else None
        r = run_bench(args.reps, args.pingpong, args.duration, args.free_duration,
                      realtime_duration=getattr(args, "realtime_duration", 1.0), realtime_controller=controller,
                      only_realtime=getattr(args, "only", None) == "realtime")
    _print(r)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(r, indent=2))
    print(f"bench: {args.out.resolve()}")
    return 0
