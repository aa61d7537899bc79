"""``ntzcb-sil catch-study`` (or ``make catch``): the AMB failure caught by the NTZCB and by a conventional
catcher bearing, side by side (the comparison the paper is about; docs/catch.md, docs/catch-comparison.md).

The same scenario, ``amb_failure`` (levitated, left-AMB failure at ``failure.time``), at 10, 20 and 30 kr/min,
onto four catchers: the NTZCB with the paper's parameters, the NTZCB with a damped pedestal rail
(``ntzcb.rail_damping``), and the conventional bearing (``catcher.kind=conventional``, documented defaults) at two
friction coefficients. Plus the runs that show what the outcome depends on (clearance, friction with a large
unbalance and a lightly damped housing). Every case runs on the batch path (:func:`ntzcb_sil.run.batch_loop.run_batch`,
the ROS lockstep path to the bit: ``tests/test_contacts_topic.py``) with the contact record of
``sim.contacts_always``, once at the run's step and once at half of it; the drop metrics
(:mod:`ntzcb_sil.analysis.drop`) of both, figures into ``--out`` and the document ``--doc``.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ntzcb_sil.analysis.drop import drops_of
from ntzcb_sil.run import scenario as scen
from ntzcb_sil.studies.executor import ExecutorLost
from ntzcb_sim_node.core.config import Value
from ntzcb_sim_node.core.plant import auto_substeps

SPEEDS = (10000.0, 20000.0, 30000.0)
DURATION = 1.0  # [s] simulated per run: the failure at 50 ms, then 0.95 s of catch and settling
RAIL_DAMPING = 20.0  # [N s/m] per MSP: ζ ≈ 0.48 of the pedestal mode (docs/catch.md §4)
CATCHERS: dict[str, dict[str, Value]] = {
    "NTZCB (paper)": {},
    f"NTZCB, rail {RAIL_DAMPING:g} N s/m": {"ntzcb.rail_damping": RAIL_DAMPING},
    "conventional, μ = 0.1": {"catcher.kind": "conventional", "conventional_cb.friction": 0.1},
    "conventional, μ = 0.3": {"catcher.kind": "conventional", "conventional_cb.friction": 0.3},
}
# What the outcome depends on, at 30 kr/min (docs/catch-comparison.md §3).
SENSITIVITY: dict[str, dict[str, Value]] = {
    "conventional, μ = 0.1, clearance 0.125 mm": {"catcher.kind": "conventional",
                                                   "conventional_cb.clearance": 0.125e-3},
    "conventional, μ = 0.3, housing 10 N s/m, unbalance 20 µm": {
        "catcher.kind": "conventional", "conventional_cb.friction": 0.3, "conventional_cb.housing_damping": 10.0,
        "rotor.unbalance": 20e-6},
    "NTZCB (paper), unbalance 20 µm": {"rotor.unbalance": 20e-6},
    f"NTZCB, rail {RAIL_DAMPING:g} N s/m, Coulomb 0.5 N": {"ntzcb.rail_damping": RAIL_DAMPING,
                                                           "ntzcb.rail_friction": 0.5},
}


@dataclass(frozen=True)
class Case:
    name: str
    catcher: str
    speed_rpm: float
    sets: dict[str, Value]
    traces: bool = False
    duration: float = DURATION  # [s] simulated (a field: a case run on a Dask worker carries it there)


@dataclass
class Result:
    case: Case
    metrics: dict[str, Any]
    finer: dict[str, Any]
    substeps: int
    stopped: str
    wall_s: float
    traces: dict[str, np.ndarray] = field(default_factory=dict)


def cases() -> list[Case]:
    out = [Case(f"{name} @ {rpm / 1000:g} kr/min", name, rpm, {**sets, "rotor.speed_rpm": rpm}, rpm == SPEEDS[-1],
                DURATION) for rpm in SPEEDS for name, sets in CATCHERS.items()]
    out += [Case(f"{name} @ 30 kr/min", name, 30000.0, {**sets, "rotor.speed_rpm": 30000.0}, False, DURATION)
            for name, sets in SENSITIVITY.items()]
    return out


def repeat_command(case: Case) -> str:
    """The command that reproduces a case's numbers over ROS (bag, then report: drop.json)."""
    sets = " ".join(f"--set {k}={v!r}" if isinstance(v, float) else f"--set {k}={v}"
                    for k, v in sorted({**case.sets, "sim.contacts_always": "true"}.items()))
    return (f"ntzcb-sil run amb_failure --in-process {sets} --duration {case.duration:g} --bag BAG && "
            "ntzcb-sil report BAG")


def _run(case: Case, substeps: int = 0) -> tuple[list[dict[str, Any]], Any]:
    from ntzcb_sil.run.batch_loop import run_batch

    sets = {**case.sets, "sim.contacts_always": True, **({"sim.substeps": substeps} if substeps else {})}
    cfg = scen.resolve(scen.load("amb_failure"), sets, case.duration)
    tr = run_batch(cfg)
    events = [(e.kind, e.target, e.t_apply) for e in tr.events]
    return drops_of(tr.t, tr.y, tr.contacts, events, cfg.plant), tr


def evaluate(case: Case) -> Result:
    """Run one case at its step and at half of it (never raises: a failed run is a result with its reason)."""
    t0 = time.perf_counter()
    cfg = scen.resolve(scen.load("amb_failure"), dict(case.sets), case.duration)
    n_sub = auto_substeps(cfg.plant, 1.0 / cfg.pid.rate_hz)
    drops, tr = _run(case)
    fine, _ = _run(case, 2 * n_sub)
    res = Result(case, drops[0] if drops else {}, fine[0] if fine else {}, n_sub, tr.stopped,
                 time.perf_counter() - t0)
    if case.traces and tr.contacts is not None:
        c = tr.contacts
        res.traces = {"t": tr.t, "xb": tr.y[:, 0], "yb": tr.y[:, 1], "tc": c.t, "peak": c.peak.max(axis=1),
                      "race_speed": c.race_speed, "energy": c.energy}
    return res


def run_study(jobs: int = 2, scheduler: str | None = None) -> list[Result]:
    """Every case: in this process (``jobs`` 1), a local pool of ``jobs`` processes, or (``scheduler``) as Dask
    tasks on that cluster (:mod:`ntzcb_sil.studies.cluster`; ``local``: a local cluster of ``jobs`` workers),
    the results in the order of :func:`cases` and the same to the bit wherever they ran."""
    todo = cases()
    if scheduler:
        from ntzcb_sil.studies.cluster import DaskExecutor

        with DaskExecutor(scheduler, jobs) as ex:
            return ex.map(evaluate, todo)
    if jobs <= 1:
        return [evaluate(c) for c in todo]
    with cf.ProcessPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(evaluate, todo))


def cmd_catch_study(args: argparse.Namespace) -> int:
    from ntzcb_sil.studies.catch_doc import write_doc
    from ntzcb_sil.studies.catch_plots import write_figures

    out, doc = Path(args.out), Path(args.doc)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        results = run_study(args.jobs, getattr(args, "scheduler", None))
    except ExecutorLost as e:  # the cluster went away: nothing written (the study is one table)
        print(f"ntzcb-sil: catch-study: {e}", file=sys.stderr)
        return 1
    wall = time.perf_counter() - t0
    figures = write_figures(results, out)
    table = [{"case": r.case.name, "catcher": r.case.catcher, "speed_rpm": r.case.speed_rpm, "sets": r.case.sets,
              "metrics": r.metrics, "finer": r.finer, "substeps": r.substeps, "stopped": r.stopped,
              "wall_s": r.wall_s, "command": repeat_command(r.case)} for r in results]
    (out / "catch_study.json").write_text(json.dumps(table, indent=1, sort_keys=True, default=str) + "\n")
    if not args.no_doc:
        doc.parent.mkdir(parents=True, exist_ok=True)
        write_doc(results, figures, doc, wall, os.path.relpath(out, doc.parent))
        print(f"document: {doc}")
    print(f"catch study: {len(results)} cases in {wall:.0f} s wall; figures and catch_study.json in {out}")
    return 0
