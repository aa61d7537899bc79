"""The ``ntzcb-sil`` command.

``ntzcb-sil run SCENARIO [--set KEY=VALUE ...] [--duration S] [--bag DIR] [--in-process] [--no-bag]``
``ntzcb-sil demo``: the ``amb_failure`` scenario at 30,000 rpm, recorded, with its summary.
``ntzcb-sil scenarios``: list the shipped scenarios. ``ntzcb-sil check SCENARIO [--set ...]``: validate only.

Exit codes: 0 success, 1 the run failed (peer died, data lost, interrupted), 2 bad configuration.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ntzcb_sim_node.config import ConfigError

from . import scenario as scen


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario name (see `ntzcb-sil scenarios`) or path to a scenario YAML")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter by its dotted name, e.g. rotor.speed_rpm=10000 (repeatable)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (sets sim.duration)")


# Further subcommands live in their own modules; each provides ``register(subparsers)`` (adding a parser
# with ``set_defaults(handler=...)``) and its handler ``(args) -> exit code``.
PLUGIN_MODULES = (
    "ntzcb_sil.replay",  # replay BAG
    "ntzcb_sil.diff",  # diff BAG_A BAG_B
    "ntzcb_sil.rerun",  # rerun BAG
    "ntzcb_sil.report",  # report BAG
    "ntzcb_sil.repair",  # repair BAG (after a killed recorder)
    "ntzcb_sil.sweep",  # sweep SCENARIO --grid ...
    "ntzcb_sil.paper",  # paper (Fig. 3 / Fig. 4 studies)
    "ntzcb_sil.bench",  # bench
)


def _register_plugins(sub: Any) -> None:
    for name in PLUGIN_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue
            raise
        mod.register(sub)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="ntzcb-sil", description="AMB rotor + NTZCB software-in-the-loop bench")
    sub = ap.add_subparsers(dest="cmd", required=True)
    run = sub.add_parser("run", help="run a scenario over ROS 2 and record a bag")
    _add_config_args(run)
    run.add_argument("--bag", type=Path, default=None, help="bag directory to create (default bags/NAME-TIME)")
    run.add_argument("--no-bag", action="store_true", help="do not record")
    run.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    run.add_argument("--in-process", action="store_true", help="compose all nodes in one executor")
    run.add_argument("--timeout", type=float, default=None, help="wall-clock limit [s]")
    sub.add_parser("demo", help="amb_failure at 30,000 rpm, recorded")
    sub.add_parser("scenarios", help="list shipped scenarios")
    chk = sub.add_parser("check", help="validate a scenario and overrides without running")
    _add_config_args(chk)
    _register_plugins(sub)
    return ap


def summarize_bag(bag: Path) -> dict[str, Any]:
    """The figures an AMB engineer looks at first, from the recorded bag."""
    from .bagread import read_bag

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
    out["events"] = [f"t={e['t_apply']:.4f}s {e['kind']} {e['target']} ({e['source']})" for e in c.events
                     if e["kind"] not in ("armed", "run_complete", "recorder_ready", "controller_ready")]
    return out


def cmd_run(args: argparse.Namespace, name: str | None = None, sets: dict[str, Any] | None = None) -> int:
    from .run import default_bag_dir, main_print, run_graph

    sc = scen.load(name or args.scenario)
    cfg = scen.resolve(sc, sets if sets is not None else scen.parse_sets(args.sets), args.duration)
    scen.preflight(cfg)  # before any file or process exists
    bag = None if getattr(args, "no_bag", False) else (args.bag or default_bag_dir(sc.name))
    if bag is not None and bag.exists():
        raise ConfigError("--bag", str(bag), "exists already (bags are never overwritten; choose another path)")
    if bag is not None:
        bag.parent.mkdir(parents=True, exist_ok=True)
    print(f"ntzcb-sil: {sc.name}: {sc.description}")
    print(f"  mode {cfg.sim.time_mode}, {cfg.pid.rate_hz:g} Hz, {cfg.sim.duration} s simulated, "
          f"{'in-process' if getattr(args, 'in_process', False) else 'separate processes'}")
    res = run_graph(cfg, sc.name, bag, in_process=getattr(args, "in_process", False),
                    storage=getattr(args, "storage", "mcap"), wall_timeout=getattr(args, "timeout", None))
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


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.cmd == "scenarios":
            for n in scen.available():
                print(f"{n:14s} {scen.load(n).description}")
            return 0
        if args.cmd == "check":
            cfg = scen.resolve(scen.load(args.scenario), scen.parse_sets(args.sets), args.duration)
            report = scen.preflight(cfg)
            print(f"ok: {len(cfg.flat)} parameters valid; failures: {cfg.failures()}")
            print(f"{'' if report.stable else 'WARNING (controller.force): '}{report.message()}")
            return 0
        if args.cmd == "run":
            return cmd_run(args)
        handler = getattr(args, "handler", None)
        if handler is not None:
            return int(handler(args))
        if args.cmd == "demo":
            from .run import default_bag_dir

            ns = argparse.Namespace(bag=default_bag_dir("amb_failure"), no_bag=False, storage="mcap",
                                    in_process=False, timeout=600.0, duration=None)
            code = cmd_run(ns, name="amb_failure", sets={"rotor.speed_rpm": 30000.0})
            if code == 0:
                from .report import write_report

                print(f"report: {write_report(ns.bag, ns.bag / 'report')}")
            return code
    except ConfigError as e:
        print(f"ntzcb-sil: error: {e}", file=sys.stderr)
        return 2
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
