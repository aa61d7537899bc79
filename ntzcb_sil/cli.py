"""The ``ntzcb-sil`` command: parses the arguments and dispatches; every command lives with its concern.

* ``run``, ``check``, ``scenarios``: :mod:`ntzcb_sil.run.command`; ``demo``: :mod:`ntzcb_sil.demo`
* ``replay``: :mod:`ntzcb_sil.replay.command`; ``rerun``: :mod:`ntzcb_sil.replay.rerun`
* ``diff``: :mod:`ntzcb_sil.bag.diff_command`; ``repair``: :mod:`ntzcb_sil.bag.repair`
* ``report``: :mod:`ntzcb_sil.report.report`; ``sweep``: :mod:`ntzcb_sil.studies.sweep`;
  ``paper``: :mod:`ntzcb_sil.studies.paper`; ``grade``: :mod:`ntzcb_sil.studies.grade`;
  ``catch-study``: :mod:`ntzcb_sil.studies.catch_study`;
  ``bench``: :mod:`ntzcb_sil.bench.bench`; ``conformance``: :mod:`ntzcb_sil.conformance.command`

A command's module is imported only when it runs. Exit codes: 0 success, 1 the run failed (peer died, data
lost, interrupted), 2 bad configuration or usage: a bad option value (checked here, by its type), a
:class:`~ntzcb_sim_node.core.config.ConfigError`, or a bag path that is not a readable bag
(:class:`~ntzcb_sil.bag.path.BagPathError`), each as one line on stderr.
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ntzcb_sil.bag.path import BagPathError
from ntzcb_sil.studies import point, sweep
from ntzcb_sim_node.core.config import ConfigError

Handler = Callable[[argparse.Namespace], int]


def _lazy(module: str, name: str) -> Handler:
    """A handler that imports ``module`` only when the command runs."""

    def run(args: argparse.Namespace) -> int:
        return int(getattr(importlib.import_module(module), name)(args))

    return run


class _Parser(argparse.ArgumentParser):
    """Usage errors on one line (with where to look), exit code 2."""

    def error(self, message: str) -> Any:
        self.exit(2, f"{self.prog}: error: {message} (see `{self.prog} --help`)\n")


def _checked(conv: Callable[[str], Any], ok: Callable[[Any], bool], what: str) -> Callable[[str], Any]:
    """An argparse ``type``: ``conv(text)`` that must satisfy ``ok`` (``what`` says the bound)."""

    def parse(text: str) -> Any:
        try:
            value = conv(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} must be {what}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(f"{text!r} must be {what}")
        return value

    return parse


POSITIVE = _checked(float, lambda v: math.isfinite(v) and v > 0, "a finite number > 0")
NON_NEGATIVE = _checked(float, lambda v: math.isfinite(v) and v >= 0, "a finite number >= 0")
POSITIVE_INT = _checked(int, lambda v: v >= 1, "an integer >= 1")
NON_NEGATIVE_INT = _checked(int, lambda v: v >= 0, "an integer >= 0")
DOMAIN_ID = _checked(int, lambda v: 0 <= v <= 101, "a ROS domain id in [0, 101]")
DOMAIN_HELP = ("ROS domain to run in, exactly (0..101); default: $ROS_DOMAIN_ID if set, else one reserved for this "
               "run among 20..101 that no other run on the host uses")
STORAGE_HELP = "storage of the new bag: mcap (default) or sqlite3 (rosbag2's older format)"
BAG_HELP = "a bag: its folder, or the .mcap/.db3 file in it"

SWEEP_DESCRIPTION = """\
Run a parameter grid: the Cartesian product of the --grid values (the first key outermost), on top of
the scenario and the --set values. KEY=V1,V2,... lists values; KEY=START:STOP:STEP is an inclusive
numeric range. Every point is validated before anything runs.

Paths: batch (default) runs the pure plant and controller cores in --jobs worker processes; ros runs each
point as its own `ntzcb-sil run` process, --jobs at a time, each in a ROS domain it reserves for itself
(or --ros-domain-base + slot). Both give the same numbers.

Output (--out, default out/sweeps/SCENARIO-HASH, HASH of the sweep's settings): results.csv (one row per
point: grid values, status, 1X and raw pk-pk in um, analytic 1X, timing), points/ID.json (per point),
bags/ID (ros path), sweep.json (settings and timing).

Resumable: points already in the table with status ok are kept and skipped, everything else is run. A
killed sweep leaves a valid table; --fresh discards earlier results.
"""

PAPER_DESCRIPTION = """\
The studies of Zhu & Zheng (2017), Figs. 3a, 3b and 4, and the runs that explain them; one command
regenerates every figure, the data tables and docs/paper-comparison.md.

  Fig. 3a  pk-pk of xb vs speed 5-30 kr/min for mp = 0.075, 0.125, 0.175, 0.225 kg (ks = 1e3 N/m)
  Fig. 3b  the same for ks = 1.5e5, 1e5, 5e4, 1e4 N/m (mp = 0.175 kg)
           (each a sweep of paper_ntzcb on the batch path, 0.5 s from rest per point; steady 1X fitted
           after 0.1 s and raw pk-pk over 0-50 ms, with the linear 1X beside them)
  Fig. 4   xb and xs at 30,000 r/min over 50 ms (and 0.5 s, which shows the two-frequency wave)
  also     the raw pk-pk window length, the rotor angle at t = 0, the control rate, where -Kd acts and
           where the unbalance sits, each a repeatable run

--bench runs the same Fig. 3 points through the ROS lockstep path (one `ntzcb-sil run` process and ROS
domain each), timed and compared number for number with the batch path. Work data go to --work (default
out/paper); figures, CSV tables and paper-results.json to --out (default docs/figures).
"""


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", help="scenario name (see `ntzcb-sil scenarios`) or path to a scenario YAML")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter by its dotted name, e.g. rotor.speed_rpm=10000 (repeatable)")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (sets sim.duration; > 0)")


def _add_run(sub: Any) -> None:
    run = sub.add_parser("run", help="run a scenario over ROS 2 and record a bag")
    _add_config_args(run)
    run.add_argument("--bag", type=Path, default=None, help="bag directory to create (default bags/NAME-TIME)")
    run.add_argument("--no-bag", action="store_true", help="do not record")
    run.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help=STORAGE_HELP)
    run.add_argument("--in-process", action="store_true", help="compose all nodes in one executor")
    run.add_argument("--timeout", type=POSITIVE, default=None, help="wall-clock limit [s] (> 0)")
    run.add_argument("--domain", type=DOMAIN_ID, default=None, metavar="N", help=DOMAIN_HELP)
    run.add_argument("--controller", default=None, metavar="COMMAND",
                     help="start this command instead of our controller (separate processes only), with the run's "
                     "--ros-args --params-file appended and NTZCB_RUN_ID, NTZCB_RATE_HZ, NTZCB_PARAMS_FILE set; "
                     "what it must do: docs/controller-contract.md")
    run.set_defaults(handler=_lazy("ntzcb_sil.run.command", "cmd_run"))
    demo = sub.add_parser("demo", help="amb_failure at 30,000 rpm, recorded")
    demo.set_defaults(handler=_lazy("ntzcb_sil.demo", "cmd_demo"))
    sc = sub.add_parser("scenarios", help="list shipped scenarios")
    sc.set_defaults(handler=_lazy("ntzcb_sil.run.command", "cmd_scenarios"))
    chk = sub.add_parser("check", help="validate a scenario and overrides without running")
    _add_config_args(chk)
    chk.set_defaults(handler=_lazy("ntzcb_sil.run.command", "cmd_check"))


def _add_replay_cmd(sub: Any) -> None:
    p = sub.add_parser("replay", help="republish a bag on its topics, or replay its sensors into a controller",
                       description="Playback (the default) republishes the bag's messages with their timing; "
                       "--controller feeds its sensor samples to a controller instead. The options of one mode "
                       "are refused in the other.")
    p.add_argument("bag", type=Path, help=BAG_HELP)
    p.add_argument("--rate", type=NON_NEGATIVE, default=1.0, help="playback speed factor (0: as fast as possible)")
    p.add_argument("--loop", action="store_true", help="repeat until interrupted")
    p.add_argument("--start", type=NON_NEGATIVE, default=None, help="start offset [s of bag time]")
    p.add_argument("--end", type=NON_NEGATIVE, default=None, help="end offset [s of bag time], >= --start")
    p.add_argument("--topics", nargs="+", default=[], help="topics to replay (default: all; each must be in the bag)")
    p.add_argument("--clock", type=POSITIVE, nargs="?", const=100.0, default=None, metavar="HZ",
                   help="publish /clock with the playback time at HZ (default 100; replaces the recorded /clock)")
    p.add_argument("--remap", action="append", default=[], metavar="FROM:=TO", help="publish FROM on TO")
    p.add_argument("--wait-subscribers", type=NON_NEGATIVE_INT, default=0, metavar="N",
                   help="wait until every topic has N subscribers before playing")
    p.add_argument("--delay", type=NON_NEGATIVE, default=0.0, help="wall seconds to wait before playing")
    p.add_argument("--controller", action="store_true",
                   help="controller in the loop: feed the recorded sensors to a controller, record its commands")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="with --controller: override a recorded parameter (repeatable)")
    p.add_argument("--pure", action="store_true", help="with --controller: the controller core without ROS")
    p.add_argument("--domain", type=DOMAIN_ID, default=None, metavar="N",
                   help=f"with --controller (ROS): {DOMAIN_HELP}")
    p.add_argument("--bag", dest="out", type=Path, default=None,
                   help="with --controller: output bag (required; never overwritten)")
    p.set_defaults(handler=_lazy("ntzcb_sil.replay.command", "cmd_replay"))


def _add_diff_cmd(sub: Any) -> None:
    p = sub.add_parser("diff", help="compare two bags topic by topic with tolerances")
    p.add_argument("bag_a", type=Path, help=f"{BAG_HELP} (A)")
    p.add_argument("bag_b", type=Path, help=f"{BAG_HELP} (B)")
    p.add_argument("--topics", nargs="+", default=[], help="topics to compare (default: all in both)")
    p.add_argument("--atol", type=NON_NEGATIVE, default=0.0, help="absolute tolerance of numeric fields (>= 0)")
    p.add_argument("--rtol", type=NON_NEGATIVE, default=0.0, help="relative tolerance of numeric fields (>= 0)")
    p.add_argument("--field-atol", action="append", default=[], metavar="FIELD=ATOL",
                   help="absolute tolerance (>= 0) of one field, e.g. i_xb=1e-9 (repeatable)")
    p.add_argument("--exact", action="store_true", help="bit-for-bit comparison of floating-point values")
    p.add_argument("--ignore", action="append", default=[], metavar="FIELD",
                   help="do not compare FIELD (or TOPIC:FIELD), e.g. header.stamp.sec (repeatable)")
    p.add_argument("--limit", type=POSITIVE_INT, default=5, help="differing fields shown per topic")
    p.set_defaults(handler=_lazy("ntzcb_sil.bag.diff_command", "cmd_diff"))


def _add_rerun(sub: Any) -> None:
    p = sub.add_parser("rerun", help="reproduce a lockstep run from its bag and show it is identical")
    p.add_argument("bag", type=Path, help=f"{BAG_HELP}, of a whole lockstep run")
    p.add_argument("--bag", dest="out", type=Path, default=None, help="new bag (default BAG-rerun)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--in-process", dest="in_process", action="store_true", default=None,
                   help="compose the nodes in one process (default: as recorded)")
    g.add_argument("--processes", dest="in_process", action="store_false", help="separate processes")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help=STORAGE_HELP)
    p.add_argument("--timeout", type=POSITIVE, default=None, help="wall-clock limit [s] (> 0)")
    p.add_argument("--domain", type=DOMAIN_ID, default=None, metavar="N", help=DOMAIN_HELP)
    p.set_defaults(handler=_lazy("ntzcb_sil.replay.rerun", "cmd_rerun"))


def _add_report(sub: Any) -> None:
    p = sub.add_parser("report", help="print and plot the engineering summary of a bag (PNGs, HTML, Markdown)")
    p.add_argument("bag", type=Path, help=f"{BAG_HELP}; the bag of a killed recorder is read up to its last "
                   "complete chunk, with a warning")
    p.add_argument("--out", type=Path, default=None, help="output directory (default BAG/report)")
    p.add_argument("--no-convergence", action="store_true",
                   help="drop.json without the same run at half the step (the convergence of each metric)")
    p.set_defaults(handler=_lazy("ntzcb_sil.report.report", "cmd_report"))


def _add_repair(sub: Any) -> None:
    p = sub.add_parser("repair", help="rebuild the bag of a killed recorder (readable up to its last flush)")
    p.add_argument("bag", type=Path, help=BAG_HELP)
    p.add_argument("--force", action="store_true", help="rebuild even if the bag looks complete")
    p.set_defaults(handler=_lazy("ntzcb_sil.bag.repair", "cmd_repair"))


def _add_scheduler(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run the points on the Dask cluster of this scheduler (tcp://HOST:PORT or a scheduler "
                   "file; `local`: a local cluster of --jobs workers); default: local processes")


def _add_sweep(sub: Any) -> None:
    p = sub.add_parser("sweep", help="run a parameter grid (batch or ROS path), resumable, into a results table",
                       description=SWEEP_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario name or YAML path")
    p.add_argument("--grid", action="append", default=[], required=True, metavar="KEY=V1,V2,...",
                   help="grid values of one parameter (repeatable); KEY=START:STOP:STEP is an inclusive range")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="fixed override for every point (repeatable)")
    p.add_argument("--duration", type=POSITIVE, default=sweep.DEFAULT_DURATION,
                   help=f"simulated seconds per point, from rest (default {sweep.DEFAULT_DURATION})")
    p.add_argument("--settle", type=POSITIVE, default=sweep.DEFAULT_SETTLE,
                   help=f"1X fit starts after this many simulated seconds (default {sweep.DEFAULT_SETTLE})")
    p.add_argument("--window", type=POSITIVE, default=sweep.DEFAULT_WINDOW,
                   help=f"raw pk-pk over [0, WINDOW) from rest [s] (default {sweep.DEFAULT_WINDOW}, the paper's "
                   "Fig. 4)")
    p.add_argument("--path", choices=point.PATHS, default="batch", help="batch (pure core) or ros (ntzcb-sil run)")
    p.add_argument("--jobs", "-j", type=POSITIVE_INT, default=os.cpu_count() or 1, help="parallel workers")
    _add_scheduler(p)
    p.add_argument("--out", type=Path, default=None, help="output directory (default out/sweeps/SCENARIO-HASH)")
    p.add_argument("--fresh", action="store_true", help="discard the results already in --out")
    p.add_argument("--traces", action="store_true", help="also save each point's t, y, u (points/ID.npz)")
    p.add_argument("--ros-domain-base", type=DOMAIN_ID, default=None,
                   help="ros path: worker slot i uses ROS_DOMAIN_ID BASE+i (default: each point's run reserves a "
                   "domain no other run uses)")
    p.add_argument("--timeout", type=POSITIVE, default=600.0, help="ros path: wall-clock limit per point [s]")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_lazy("ntzcb_sil.studies.sweep", "cmd_sweep"))


def _add_paper(sub: Any) -> None:
    p = sub.add_parser("paper", help="the paper's Fig. 3a/3b/4 studies, figures and comparison document",
                       description=PAPER_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("docs/figures"), help="figures and tables (default docs/figures)")
    p.add_argument("--work", type=Path, default=Path("out/paper"), help="sweep data (default out/paper)")
    p.add_argument("--doc", type=Path, default=Path("docs/paper-comparison.md"),
                   help="comparison document to write (default docs/paper-comparison.md)")
    p.add_argument("--no-doc", action="store_true", help="do not write the comparison document")
    p.add_argument("--jobs", "-j", type=POSITIVE_INT, default=os.cpu_count() or 1, help="parallel workers")
    _add_scheduler(p)
    p.add_argument("--bench", action="store_true", help="also run Fig. 3 points on the ROS path and compare")
    p.add_argument("--resume", action="store_true", help="keep finished points of an earlier run (timing then "
                   "covers only the points run now)")
    p.add_argument("--ros-domain-base", type=DOMAIN_ID, default=None,
                   help="bench: ROS_DOMAIN_ID of the first worker")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(handler=_lazy("ntzcb_sil.studies.paper", "cmd_paper"))


CATCH_DESCRIPTION = """\
The AMB failure (scenario amb_failure) at 10, 20 and 30 kr/min caught by the NTZCB (the paper's parameters,
and with a damped pedestal rail) and by a conventional catcher bearing (at two friction coefficients), plus
the runs that show what the outcome depends on; each run at its step and at half of it. Writes the figures and
catch_study.json into --out and the comparison document --doc (docs/catch.md defines the metrics).
"""


def _add_catch_study(sub: Any) -> None:
    p = sub.add_parser("catch-study", help="NTZCB against a conventional catcher bearing: drop metrics, figures, "
                       "docs/catch-comparison.md", description=CATCH_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("docs/figures"), help="figures and data (default docs/figures)")
    p.add_argument("--doc", type=Path, default=Path("docs/catch-comparison.md"),
                   help="comparison document to write (default docs/catch-comparison.md)")
    p.add_argument("--no-doc", action="store_true", help="do not write the comparison document")
    p.add_argument("--jobs", "-j", type=POSITIVE_INT, default=os.cpu_count() or 1, help="parallel workers")
    _add_scheduler(p)
    p.set_defaults(handler=_lazy("ntzcb_sil.studies.catch_study", "cmd_catch_study"))


GRADE_DESCRIPTION = """\
Measure the input sensitivity Gs = (signal after the summing point) / (excitation) of every active AMB axis in
the closed loop (ISO 14839-3: a stepped sine summed with the axis's measured displacement before the control
law, the other loops closed, the rotor at rotor.speed_rpm), beside the linear prediction of the same digital
loop (rate, delay), and grade it on the peak |Gs|: zone A < 3 (9.5 dB), B < 4 (12 dB), C < 5 (14 dB), D above.
Also grades the vibration of the unexcited run per ISO 14839-2 (peak displacement against 0.3, 0.4, 0.5 of the
minimum clearance of each end). A coarse log sweep is refined around the largest |Gs| until it stays put.

Paths: batch (default) runs the pure plant and controller cores; ros runs the real nodes (each sweep a
recorded run in DIR/bags). Both give the same numbers. --controller "COMMAND" grades a user's controller on
the ros path, the plant adding the excitation to the reading it publishes (--controller-model FILE: the
prediction from its law; examples/lead_pid). Output in --out (default out/grade/SCENARIO):
sensitivity.json, sensitivity.csv, sensitivity.png, vibration.json, settings.json, summary.md. docs/grading.md
explains the method and grades the paper's PID.
"""


def _add_grade(sub: Any) -> None:
    p = sub.add_parser("grade", help="measure and grade the loop's sensitivity (ISO 14839-3) and vibration (-2)",
                       description=GRADE_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario name or YAML path (its scheduled failures are left out)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter by its dotted name (repeatable)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default out/grade/SCENARIO)")
    p.add_argument("--path", choices=("batch", "ros"), default="batch", help="batch (pure cores) or ros (the nodes)")
    p.add_argument("--in-process", action="store_true", help="ros path: compose the nodes in one process")
    p.add_argument("--axes", default="", metavar="A,B", help="axes to grade (default: every active AMB axis)")
    p.add_argument("--amplitude", type=_checked(float, lambda v: 0 < v <= 1e-3, "in (0, 1e-3] m"), default=1e-6,
                   help="excitation amplitude [m] (default 1e-6)")
    p.add_argument("--f-min", type=POSITIVE, default=10.0, help="lowest frequency of the sweep [Hz] (default 10)")
    p.add_argument("--f-max", type=POSITIVE, default=None,
                   help="highest frequency [Hz] (default 0.95 of the Nyquist frequency)")
    p.add_argument("--points", type=_checked(int, lambda v: v >= 3, "an integer >= 3"), default=48,
                   help="points of the coarse log sweep (default 48)")
    p.add_argument("--settle", type=POSITIVE, default=None,
                   help="settling time per step [s] (default: 9 time constants of the least damped mode)")
    p.add_argument("--frequencies", default=None, metavar="F1,F2,...",
                   help="measure at these frequencies only [Hz] (no sweep, no refinement)")
    p.add_argument("--controller", default=None, metavar="COMMAND",
                   help="grade a user's controller (docs/controller-contract.md) in place of ours: the ros path, "
                        "the excitation summed in the plant (controller.excite_at=plant)")
    p.add_argument("--controller-model", default=None, metavar="FILE",
                   help="with --controller: JSON of its per-axis discrete law (rate_hz, ad, bd, cd, dd) for the "
                        "prediction and the settling time (without: no prediction)")
    p.set_defaults(handler=_lazy("ntzcb_sil.studies.grade", "cmd_grade"))


def _add_bench(sub: Any) -> None:
    p = sub.add_parser("bench", help="measure the loop against the transport ceiling (JSON)")
    p.add_argument("--out", type=Path, default=Path("bench.json"), help="JSON file to write (default bench.json)")
    p.add_argument("--reps", type=POSITIVE_INT, default=5, help="rounds (every variant once per round)")
    p.add_argument("--pingpong", type=POSITIVE_INT, default=5000,
                   help="round trips per cross-process ping-pong measurement (in-process: 4x)")
    p.add_argument("--duration", type=POSITIVE, default=0.5,
                   help="simulated seconds per cross-process closed-loop run (in-process: 4x)")
    p.add_argument("--free-duration", type=POSITIVE, default=0.05,
                   help="simulated seconds of the free-running runs")
    p.add_argument("--realtime-duration", type=POSITIVE, default=1.0,
                   help="simulated seconds of each realtime run (the real-time figure)")
    p.add_argument("--realtime-controller", default=None, metavar="COMMAND",
                   help="a controller command (quoted) for the real-time figure's 5 kHz cross-process variant of "
                   "a user's controller (default: the example controller in examples/, if present)")
    p.add_argument("--only", choices=["realtime"], default=None,
                   help="run only this figure (realtime: the real-time figure alone, e.g. with "
                   "--realtime-duration 0.2 as a quick check)")
    p.add_argument("--domain", type=DOMAIN_ID, default=None, metavar="N",
                   help="ROS domain of every graph the bench starts, exactly; default: $ROS_DOMAIN_ID if set, else "
                   "one reserved for the bench")
    p.set_defaults(handler=_lazy("ntzcb_sil.bench.bench", "cmd_bench"))


CONFORMANCE_DESCRIPTION = """\
Check a controller of your own against the contract of docs/controller-contract.md: two short recorded runs
with COMMAND started in place of our controller (levitated 0.1 s; amb_failure, the left AMB failing at 20 ms,
0.1 s), one row per check: joins (the controller_ready handshake, not refused), lockstep (every sample answered
once, seq and stamp the sample's, no watchdog timeout), holds the rotor (within half the clearance),
survives an AMB failure (answers to the end, the right end held), no stale commands, clean shutdown on SIGTERM
(exit code 0). A failure says why. Writes DIR/conformance.json and the bags in DIR/bags. Exit 0 all passed,
1 a check failed, 2 bad usage.
"""


def _add_conformance(sub: Any) -> None:
    p = sub.add_parser("conformance", help="check a controller command against the controller contract (pass/fail "
                       "table)", description=CONFORMANCE_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("command", metavar="COMMAND", help="the controller command line, quoted (split like a shell does)")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter in both runs, e.g. controller.rate_hz=5000 (repeatable)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default out/conformance/TIME)")
    p.set_defaults(handler=_lazy("ntzcb_sil.conformance.command", "cmd_conformance"))


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="ntzcb-sil", description="AMB rotor + NTZCB software-in-the-loop bench",
                 epilog="`ntzcb-sil COMMAND --help` explains the options of a command.")
    sub = ap.add_subparsers(dest="cmd", metavar="COMMAND", title="commands")
    for add in (_add_run, _add_replay_cmd, _add_diff_cmd, _add_rerun, _add_report, _add_repair, _add_sweep,
                _add_paper, _add_catch_study, _add_grade, _add_bench, _add_conformance):
        add(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cmd is None:  # bare `ntzcb-sil`: the usage and the command list
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.handler(args))
    except ConfigError as e:
        print(f"ntzcb-sil: error: {e}", file=sys.stderr)
        return 2
    except BagPathError as e:  # every command that takes a bag: no such path, not a bag, killed recorder, ...
        print(f"ntzcb-sil {args.cmd}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
