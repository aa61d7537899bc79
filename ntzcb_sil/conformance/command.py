"""``ntzcb-sil conformance "COMMAND" [--set KEY=VALUE ...] [--out DIR]``: a user's controller against the
contract (docs/controller-contract.md), in two short recorded runs of the graph with the command in place of
our controller:

* ``levitated`` (0.1 s simulated): joins (the handshake), lockstep, holds the rotor, no stale commands, clean
  shutdown;
* ``amb_failure`` with the left AMB failing at 20 ms (0.1 s): joins, lockstep, survives the AMB failure (answers
  to the end, no watchdog, the right end held), no stale commands, clean shutdown.

``--set`` applies to both runs (``controller.rate_hz=5000``: the plant samples at the controller's rate);
``sim.start_timeout`` is 10 s unless set. Prints one row per check (PASS, or FAIL and the reason), writes
``DIR/conformance.json`` and the two bags in ``DIR/bags/``. Exit codes: 0 every check passed, 1 a check failed,
2 bad usage (a command that cannot start, a bad ``--set``, an ``--out`` that holds bags already).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ntzcb_sil.bag.read import read_bag
from ntzcb_sil.conformance.checks import (
    Evidence,
    Row,
    holds_rotor,
    joins,
    lockstep,
    no_stale,
    shutdown,
    started,
    survives_failure,
)
from ntzcb_sil.run import scenario as scen
from ntzcb_sil.run.external import controller_argv
from ntzcb_sil.run.graph import run_graph
from ntzcb_sim_node.core.config import ConfigError

DURATION = 0.1  # [simulated s] of each run
FAILURE_TIME = 0.02  # [simulated s] the left AMB failure of the amb_failure run
START_TIMEOUT = 10.0  # [wall s] sim.start_timeout of the battery (unless --set)
WALL_LIMIT = 300.0  # [wall s] per run, beyond sim.start_timeout (a run that hangs is stopped)
Check = Callable[[Evidence], Row]
BATTERY: tuple[tuple[str, dict[str, Any], tuple[Check, ...]], ...] = (
    ("levitated", {}, (joins, lockstep, holds_rotor, no_stale, shutdown)),
    ("amb_failure", {"failure.time": FAILURE_TIME}, (joins, lockstep, survives_failure, no_stale, shutdown)),
)


def default_out() -> Path:
    base = Path("out") / "conformance" / time.strftime("%Y%m%d-%H%M%S")
    out, i = base, 1
    while out.exists():
        i += 1
        out = Path(f"{base}-{i}")
    return out


def run_battery(controller: list[str], sets: dict[str, Any], out: Path) -> tuple[list[Row], dict[str, Any]]:
    """Run the battery into ``out/bags``; the rows and what each run left (for the JSON)."""
    rows: list[Row] = []
    runs: dict[str, Any] = {}
    configs = []
    for name, own, _checks in BATTERY:  # every configuration valid before anything runs
        values = {"sim.start_timeout": START_TIMEOUT, **own, **sets}
        configs.append(scen.resolve(scen.load(name), values, None if "sim.duration" in sets else DURATION))
    for (name, _own, checks), cfg in zip(BATTERY, configs, strict=True):
        bag = out / "bags" / name
        print(f"  {name}: {cfg.sim.duration:g} s at {cfg.pid.rate_hz:g} Hz ...", flush=True)
        t0 = time.monotonic()
        res = run_graph(cfg, name, bag, controller=controller, quiet=True,
                        wall_timeout=cfg.sim.start_timeout + WALL_LIMIT)
        contents = read_bag(bag, with_states=False) if res.bag is not None and bag.exists() else None
        ev = Evidence(name, {**cfg.flat, "sim.run_id": res.run_id}, res, contents)
        for check in checks:
            row = check(ev)
            if check not in (joins, shutdown) and not started(ev):  # nothing ran: joins says why
                row = Row(row.check, False, "not checked: the run never started (see joins)", name)
            rows.append(row)
        runs[name] = {"bag": str(bag.resolve()) if bag.exists() else None, "wall_s": round(time.monotonic() - t0, 2),
                      "problems": res.problems, "exit_codes": res.exit_codes, "term_seconds": res.term_seconds,
                      "summary": {k: res.summary.get(k) for k in ("steps", "commands", "stale_commands", "timeouts",
                                                                   "stopped", "problems")},
                      "controller_log_tail": res.logs.get("controller", "").strip().splitlines()[-20:]}
    return rows, runs


def format_table(rows: list[Row]) -> list[str]:
    width = max(len(r.check) for r in rows)
    runw = max(len(r.run) for r in rows)
    return [f"  {r.check:<{width}}  {r.run:<{runw}}  {'PASS' if r.ok else 'FAIL'}  {r.detail}" for r in rows]


def cmd_conformance(args: argparse.Namespace) -> int:
    controller = controller_argv(args.command)  # ConfigError (exit 2) before anything runs
    sets = scen.parse_sets(args.sets)
    out: Path = args.out or default_out()
    if (out / "bags").exists():
        raise ConfigError("--out", str(out), "holds the bags of an earlier conformance run already (choose another "
                          "folder)", "command line")
    print(f"ntzcb-sil conformance: {shlex.join(controller)}")
    rows, runs = run_battery(controller, sets, out)
    for line in format_table(rows):
        print(line)
    failed = [r for r in rows if not r.ok]
    out.mkdir(parents=True, exist_ok=True)
    doc = {"command": shlex.join(controller), "sets": sets, "passed": not failed, "rows": [r.as_dict() for r in rows],
           "runs": runs}
    (out / "conformance.json").write_text(json.dumps(doc, indent=2, default=str) + "\n")
    verdict = "every check passed" if not failed else f"{len(failed)} of {len(rows)} checks FAILED"
    print(f"{verdict}; {out / 'conformance.json'}")
    if failed:
        print(f"conformance: {verdict} (first: {failed[0].check}: {failed[0].detail})", file=sys.stderr)
    return 0 if not failed else 1
