"""The ``run``, ``scenarios`` and ``check`` commands: resolve a scenario, preflight, run, summarise.

Exit codes: 0 success, 1 the run failed (peer died, data lost, interrupted), 2 bad configuration. Ctrl-C
(SIGINT) or SIGTERM at any moment of ``run``: one line saying where the run was, a closed bag marked
interrupted (none if no sample was recorded), nothing left in the temporary directory, exit code 1.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ntzcb_sil.bag.read import read_bag
from ntzcb_sil.run import scenario as scen
from ntzcb_sil.run.domains import parse_domain
from ntzcb_sil.run.external import checked_controller
from ntzcb_sil.run.graph import RunResult, default_bag_dir, main_print, run_graph
from ntzcb_sil.run.interrupt import StopFlag
from ntzcb_sim_node.core.config import ConfigError


def summarize_bag(bag: Path) -> dict[str, Any]:
    """The figures an AMB engineer looks at first, from the recorded bag."""
    c = read_bag(bag, with_states=False)
    y = c.sensors.y * 1e6
    n = len(y)
    tail = y[int(0.8 * n):] if n else y
    out: dict[str, Any] = {"samples": n, "counts": c.counts}
    if n:
        out["max_abs_um"] = dict(zip(("xb", "yb", "xs", "ys"), np.max(np.abs(y), axis=0).round(3).tolist(),
                                     strict=True))
        out["pk_pk_last20pct_um"] = dict(zip(("xb", "yb", "xs", "ys"), np.ptp(tail, axis=0).round(3).tolist(),
                                             strict=True))
    u = c.commands["u"]
    if len(u):
        out["max_abs_current_A"] = float(np.nanmax(np.abs(u)))
    t_end = float(c.sensors.t[-1]) if n else 0.0
    out["events"] = [f"t={e['t_apply']:.4f}s {e['kind']} {e['target']} ({e['source']})"
                     + (f": not reached (the last sample is at t = {t_end:.6g} s)" if e["t_apply"] > t_end else "")
                     for e in c.events
                     if e["kind"] not in ("armed", "run_complete", "recorder_ready", "controller_ready")]
    return out


def interrupted_line(res: RunResult, rate_hz: float) -> str:
    """The one line of an interrupted run: where the plant was, and what became of the bag."""
    why = next((p for p in res.problems if p.startswith("interrupted by")), "interrupted")
    n = res.plant_samples
    where = ("before the first sample" if not n else f"at sample {n - 1} (t={(n - 1) / rate_hz:.4f} s simulated)")
    if res.bag is None or res.stats is None:
        return f"{why} {where}: nothing recorded, no bag written"
    got = res.stats.messages.get("/sensors/displacement", 0)
    held = f"{got} of the {n} samples the plant published" if n is not None else (
        f"{got} samples (the plant was killed: how far it got is not known)")
    return f"{why} {where}: bag {res.bag.resolve()} closed and marked interrupted, it holds {held}"


def cmd_run(args: argparse.Namespace, name: str | None = None, sets: dict[str, Any] | None = None) -> int:
    with StopFlag() as stop:  # a signal from here on ends the run in order (ntzcb_sil/run/interrupt.py)
        return _run(args, stop, name, sets)


def _run(args: argparse.Namespace, stop: StopFlag, name: str | None, sets: dict[str, Any] | None) -> int:
    sc = scen.load(name or args.scenario)
    sets = sets if sets is not None else scen.parse_sets(args.sets)
    cfg = scen.resolve(sc, sets, args.duration)
    controller = getattr(args, "controller", None)
    if controller is not None:  # a user's controller (docs/controller-contract.md): it must start; its law is its own
        controller = checked_controller(controller, getattr(args, "in_process", False))
    else:
        scen.preflight(cfg, changed=sets)  # before any file or process exists
    if getattr(args, "domain", None) is None and os.environ.get("ROS_DOMAIN_ID", "").strip():
        parse_domain(os.environ["ROS_DOMAIN_ID"], "ROS_DOMAIN_ID")  # an id outside 0..101: exit 2, nothing run
    for w in scen.schedule_warnings(cfg):
        print(f"ntzcb-sil: warning: {w}", file=sys.stderr)
    bag = None if getattr(args, "no_bag", False) else (args.bag or default_bag_dir(sc.name))
    if bag is not None and bag.exists():
        raise ConfigError("--bag", str(bag), "exists already (bags are never overwritten; choose another path)")
    print(f"ntzcb-sil: {sc.name}: {sc.description}")
    print(f"  mode {cfg.sim.time_mode}, {cfg.pid.rate_hz:g} Hz, {cfg.sim.duration} s simulated, "
          f"{'in-process' if getattr(args, 'in_process', False) else 'separate processes'}")
    res = run_graph(cfg, sc.name, bag, in_process=getattr(args, "in_process", False),
                    storage=getattr(args, "storage", "mcap"), wall_timeout=getattr(args, "timeout", None), stop=stop,
                    domain=getattr(args, "domain", None), controller=controller)
    if res.interrupted:  # one line (and any loss the accounting found), no summary, no node logs
        print(interrupted_line(res, cfg.pid.rate_hz), file=sys.stderr)
        for p in res.problems:
            if p.startswith("DATA LOSS"):
                print(f"ERROR: {p}", file=sys.stderr)
        return 1
    if res.summary:
        main_print(res)
    if bag is not None and bag.exists():
        s = summarize_bag(bag)
        print(f"  recorded {s['samples']} sensor samples; topics {s['counts']}")
        for key in ("max_abs_um", "pk_pk_last20pct_um"):
            if key in s:
                print(f"  {key}: {s[key]}")
        if "max_abs_current_A" in s:
            print(f"  max |command| {s['max_abs_current_A']:.3f} A")
        for e in s["events"]:
            print(f"  event {e}")
        print(f"bag: {bag.resolve()}")
    for p in res.problems:
        print(f"ERROR: {p}", file=sys.stderr)
    if res.problems:
        for name_, log in res.logs.items():
            tail = "\n    ".join(log.strip().splitlines()[-8:])
            if tail:
                print(f"  --- {name_} log (last lines):\n    {tail}", file=sys.stderr)
    return 0 if res.ok else 1


def cmd_scenarios(args: argparse.Namespace) -> int:
    for n in scen.available():
        print(f"{n:14s} {scen.load(n).description}")
    return 0


def cmd_check(args: argparse.Namespace) -> int:
    sets = scen.parse_sets(args.sets)
    cfg = scen.resolve(scen.load(args.scenario), sets, args.duration)
    report = scen.preflight(cfg, changed=sets)
    for w in scen.schedule_warnings(cfg):
        print(f"warning: {w}")
    print(f"ok: {len(cfg.flat)} parameters valid; failures: {cfg.failures()}")
    print(f"{'' if report.stable else 'WARNING (controller.force): '}{report.message()}")
    return 0
