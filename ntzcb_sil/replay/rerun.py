"""``ntzcb-sil rerun BAG``: run a recorded lockstep run again from its bag and show it is identical.

The configuration is the bag's recorded ``parameters`` (and scenario name, and in-process or not unless
``--in-process``/``--processes`` says otherwise). Failures injected through ``/inject_failure`` during the
original run are in its ``/events`` (source ``service``) with their exact ``t_apply``; they are added to
the re-run's failure schedule, so the plant applies them at the same sample. The new bag is then compared
with the original, bit for bit on decoded values: ``/sensors/displacement``, ``/amb/command`` and
``/plant/state``. Prints ``identical`` or the first differences.

Exit codes: 0 identical, 1 different or the re-run failed, 2 the bag cannot be re-run (not lockstep, no
recorded parameters, unreadable; or its record is not a whole plant run: a controller replay, a repaired
bag, an interrupted run or one that did not end cleanly, whose re-run could only come out different; a run
with a user's controller, ``run --controller``, which a re-run would replace by ours).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ntzcb_sil.bag.diff import Tolerance, diff_bags, differs, format_diff
from ntzcb_sil.bag.read import read_bag, resolve_bag, run_config

COMPARED = ("/sensors/displacement", "/amb/command", "/plant/state")
REPRODUCIBLE_MODES = ("lockstep", "realtime")  # the plant waits for every command: deterministic


class RerunError(RuntimeError):
    """The bag cannot be re-run."""


def not_a_reference(bag: Path, rc: dict[str, Any]) -> str | None:
    """Why the record of ``bag`` is not the whole of a plant run that a re-run could reproduce (``None``: it is)."""
    replay = rc.get("replay")
    if isinstance(replay, dict) or rc.get("replay"):
        src = replay.get("source", "?") if isinstance(replay, dict) else "?"
        return (f"{bag} is a controller replay (open loop, of {src}): it holds no plant run to reproduce; "
                "re-run its source bag, or replay the source again with `ntzcb-sil replay --controller`")
    if rc.get("controller") == "external":
        return (f"{bag} was run with a user's controller ({rc.get('controller_command', '?')}): a re-run starts ours; "
                "run it again with `ntzcb-sil run SCENARIO --controller \"COMMAND\"` and compare with `ntzcb-sil diff`")
    if rc.get("repaired") == "true":
        return (f"{bag} was repaired after its recorder was killed: it ends where the recorder died "
                f"({rc.get('repair_note', '')}), a re-run goes to sim.duration, so the two cannot be identical")
    if rc.get("interrupted") == "true":
        return f"{bag} records an interrupted run: it ends where the signal stopped it, a re-run would not"
    problems = rc.get("run_problems")
    if isinstance(problems, list) and problems:
        return f"{bag} records a run that did not end cleanly ({'; '.join(map(str, problems))}): nothing to reproduce"
    return None


def rerun_parameters(bag: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The parameters to re-run ``bag`` with (recorded + service-injected failures) and its run config."""
    rc = run_config(bag)
    why = not_a_reference(bag, rc)
    if why:
        raise RerunError(why)
    params = rc.get("parameters")
    if not isinstance(params, dict):
        raise RerunError(f"{bag}: no recorded parameters")
    mode = params.get("sim.time_mode", rc.get("time_mode"))
    if mode not in REPRODUCIBLE_MODES:
        raise RerunError(f"{bag}: time mode {mode!r} depends on wall-clock timing; only "
                         f"{' and '.join(REPRODUCIBLE_MODES)} runs are reproducible")
    params = dict(params)
    injected = [e for e in read_bag(bag, with_states=False).events if e["source"] == "service"]
    for e in injected:
        for key, value in (("kinds", e["kind"]), ("times", e["t_apply"]), ("targets", e["target"]),
                           ("durations", e["duration"]), ("values", e["value"])):
            params[f"failure.schedule_{key}"] = [*params.get(f"failure.schedule_{key}", []), value]
    return params, rc


def default_out(bag: Path) -> Path:
    base = bag.with_name(f"{bag.name}-rerun")
    out, i = base, 1
    while out.exists():
        i += 1
        out = bag.with_name(f"{base.name}-{i}")
    return out


def cmd_rerun(args: argparse.Namespace) -> int:
    from ntzcb_sil.run.config import validate
    from ntzcb_sil.run.graph import project_version, run_graph

    ref = resolve_bag(args.bag)  # BagPathError: one line, exit 2 (cli.main)
    if not ref.complete:
        raise ref.unfinished()
    bag = ref.folder if ref.path.is_dir() else ref.path
    try:
        params, rc = rerun_parameters(bag)
    except RerunError as e:
        print(f"ntzcb-sil rerun: error: {e}", file=sys.stderr)
        return 2
    cfg = validate(params, source=f"{bag} (recorded parameters)")
    in_process = rc.get("in_process") == "True" if args.in_process is None else args.in_process
    out: Path = args.out or default_out(bag)
    version = project_version()
    print(f"re-running {bag} ({rc.get('scenario')}, {cfg.sim.time_mode}, {cfg.pid.rate_hz:g} Hz, "
          f"{cfg.sim.duration} s, {'in-process' if in_process else 'separate processes'}) into {out}")
    if rc.get("version") != version:
        print(f"  note: recorded with version {rc.get('version')}, re-running with {version}")
    res = run_graph(cfg, str(rc.get("scenario", "rerun")), out, in_process=in_process,
                    storage=args.storage, wall_timeout=args.timeout, domain=getattr(args, "domain", None))
    for p in res.problems:
        print(f"ERROR: {p}")
    if not res.ok:
        return 1
    diffs = diff_bags(bag, out, list(COMPARED), Tolerance(exact=True))
    bad = differs(diffs, list(COMPARED))
    counts = ", ".join(f"{d.topic} {d.paired}" for d in diffs)
    if not bad:
        print(f"identical: {counts} messages, bit for bit")
        print(f"bag: {out.resolve()}")
        return 0
    print("DIFFERENT:")
    for line in format_diff(diffs):
        print(f"  {line}")
    print(f"bag: {out.resolve()}")
    return 1
