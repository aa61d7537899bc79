"""``ntzcb-sil run``: start the graph (separate processes, or composed in one executor), record, summarise.

Cross-process (default): the plant, controller and failure injector run as their ``lib/<pkg>/<exe>``
executables (what ``ros2 run`` starts) with one generated ``--params-file``; the recorder runs in this
process. In-process (``--in-process``): the same node classes share one context and one executor here.
The run ends when the plant reports ``run_complete`` (its duration) or a terminal event, on SIGINT or
SIGTERM (the bag is still closed cleanly), or when a peer process dies.

Isolation: every run has a ROS domain no other run on the host uses (:mod:`ntzcb_sil.run.domains`: reserved
for the run, or the user's ``ROS_DOMAIN_ID`` / ``--domain``), printed and recorded (``ros_domain_id``), and
a fresh random identity ``sim.run_id`` that all its nodes get and carry in their messages
(:mod:`ntzcb_sim_node.ros.foreign`); a run that met another graph ends refused or disturbed (exit 1).

A user's controller (``controller=ARGV``, ``run --controller "COMMAND"``, cross-process only) is started in
place of ours (:mod:`ntzcb_sil.run.external`, docs/controller-contract.md); our stability preflight is skipped
for it (we do not know its law), everything else is the same.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import json
import os
import secrets
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
import yaml
from ament_index_python.packages import get_package_prefix
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from msgs_config.msg import FailureEvent
from ntzcb_sil.bag.recorder import BagRecorder, RecorderNode, RecordStats
from ntzcb_sil.run.config import RunConfig, validate
from ntzcb_sil.run.domains import reserve
from ntzcb_sil.run.external import OPTION, checked_controller, controller_env, process_argv
from ntzcb_sil.run.interrupt import StopFlag
from ntzcb_sil.run.scenario import preflight
from ntzcb_sim_node.core.config import ConfigError, SimParams, Value, nested
from ntzcb_sim_node.ros.env import apply_ros_env_defaults
from ntzcb_sim_node.ros.foreign import REFUSED
from ntzcb_sim_node.ros.intra import IntraBus
from ntzcb_sim_node.ros.util import EVENT_QOS, TOPIC_EVENTS, TOPIC_SENSORS, make_executor

EXECUTABLES = (("ntzcb_sim_node", "plant"), ("amb_controller_node", "controller"),
               ("ntzcb_sim_node", "failure_injector"))


# Callbacks processed between two checks of the run loop (signals, end, dead peers): at most
# SPIN_BATCH * 5 ms of latency for those checks (in-process realtime: checked after every callback, the
# drains of the bus taking REALTIME_DRAIN each).
SPIN_BATCH = 50
REALTIME_DRAIN = 0.25  # [wall s] in-process realtime: the intra-process bus drains this long per callback
DISCOVERY_WAIT = SimParams().discovery_wait  # the default; a value the user set is kept


@dataclass
class RunResult:
    bag: Path | None
    summary: dict[str, Any]
    stats: RecordStats | None
    logs: dict[str, str] = field(default_factory=dict)
    interrupted: bool = False
    problems: list[str] = field(default_factory=list)
    domain: int = -1  # the ROS domain the run ran in
    run_id: str = ""  # its identity (sim.run_id)
    plant_samples: int | None = None  # samples the plant published (its summary, or plant_stopped): None unknown
    exit_codes: dict[str, int] = field(default_factory=dict)  # of each node process (Popen.returncode)
    term_seconds: dict[str, float] = field(default_factory=dict)  # wall s from the run's SIGTERM to its exit

    @property
    def ok(self) -> bool:
        return not self.problems


def project_version() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        rev = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty"], capture_output=True,
                             text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        rev = ""
    return rev or "unknown"


def params_file_text(flat: dict[str, Value]) -> str:
    values = {k: v for k, v in flat.items() if v != []}
    return yaml.safe_dump({"/**": {"ros__parameters": nested(values)}}, sort_keys=True)


def overrides(flat: dict[str, Value], prefixes: tuple[str, ...]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in flat.items() if k.startswith(prefixes) and v != []]


class EndWatcher(Node):
    """Without a recorder: listens on /events for the plant's ``run_complete`` summary."""

    def __init__(self, context: Context, run_id: str = "") -> None:
        super().__init__("run_watcher", context=context)
        self.run_id = run_id  # only this run's plant ends it (ntzcb_sim_node/ros/foreign.py)
        self.run_complete: str | None = None
        self.create_subscription(FailureEvent, TOPIC_EVENTS, self._on_event, EVENT_QOS)

    def _on_event(self, msg: FailureEvent) -> None:
        if msg.kind == "run_complete" and msg.source == "plant" and msg.header.frame_id == self.run_id:
            self.run_complete = msg.detail


class _Interrupted(Exception):
    """A signal arrived during start-up: skip to the wind-down."""


class _Run:
    """One run of the graph, in steps that each leave something to undo: the wind-down and :meth:`close`
    undo exactly what exists, whenever the run ends (its end, a dead peer, a timeout, or a signal at any
    moment, even before the first node exists)."""

    def __init__(self, cfg: RunConfig, flat: dict[str, Value], bag: Path | None, in_process: bool, intra: bool,
                 stop: StopFlag, controller: Sequence[str] | None = None) -> None:
        self.cfg, self.flat, self.bag, self.in_process, self.stop = cfg, flat, bag, in_process, stop
        self.controller = list(controller) if controller is not None else None  # a user's argv, or ours
        # Free-running is for latency studies: it keeps the DDS path even in-process.
        # Realtime: the executor is served every REALTIME_DRAIN s between drains of the bus (ros/intra.py).
        budget = REALTIME_DRAIN if cfg.sim.time_mode == "realtime" else None
        self.bus = IntraBus(budget=budget) if in_process and intra and cfg.sim.time_mode != "free" else None
        self.result = RunResult(bag, {}, None)
        self.tmp: Path | None = None
        self.recorder: BagRecorder | None = None
        self.created_bag = False
        self.new_dirs: list[Path] = []  # folders made for the bag (removed with an empty interrupted bag)
        self.context: Context | None = None
        self.executor: Any = None
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self.nodes: list[Node] = []
        self.rec_node: RecorderNode | None = None
        self.plant: Any = None
        self.watcher: EndWatcher | None = None
        self.ended: set[str] = set()

    def checkpoint(self) -> None:
        """Between two steps of the start-up: a signal received so far ends the run here."""
        if self.stop:
            self._note_interrupt()
            raise _Interrupted

    def _note_interrupt(self) -> None:
        if not self.result.interrupted:
            self.result.interrupted = True
            self.result.problems.append(f"interrupted by signal {self.stop.name}")

    # ------------------------------------------------------------------ start
    def start(self, meta: dict[str, str], storage: str) -> None:
        self.checkpoint()
        self.tmp = Path(tempfile.mkdtemp(prefix="ntzcb-run-"))
        params_path = self.tmp / "params.yaml"
        params_path.write_text(params_file_text(self.flat))
        self.checkpoint()
        if self.bag is not None:
            self.created_bag = not self.bag.exists()
            self.new_dirs = [d for d in (self.bag.parent, *self.bag.parent.parents) if not d.exists()]
            self.bag.parent.mkdir(parents=True, exist_ok=True)
            self.recorder = BagRecorder(self.bag, storage)
            self.result.stats = self.recorder.stats
            self.recorder.set_run_config(meta)
        self.checkpoint()
        self.context = Context()
        rclpy.init(args=[], context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.executor = make_executor(self.context)
        context, flat, bus = self.context, self.flat, self.bus
        if self.recorder is not None:
            # The recorder announces itself once it holds the injector's and the controller's start-up events
            # (the start chain, ntzcb_sim_node/ros/roll.py): the bag then has every event of the run.
            self.rec_node = RecorderNode(self.recorder, context=context, bus=bus, tap=True,
                                         peers=("injector", "controller"), run_id=str(flat["sim.run_id"]))
            self.nodes.append(self.rec_node)
        if self.in_process:
            from amb_controller_node.controller_node import CONTROLLER_PREFIXES, ControllerNode
            from ntzcb_sim_node.failure_injector_node import FailureInjectorNode
            from ntzcb_sim_node.plant_node import PLANT_PREFIXES, PlantNode

            self.plant = PlantNode(context, overrides(flat, PLANT_PREFIXES), bus=bus)
            self.nodes += [self.plant, ControllerNode(context, overrides(flat, CONTROLLER_PREFIXES), bus=bus),
                           FailureInjectorNode(context, overrides(flat, ("failure.", "sim.run_id")))]
        elif self.rec_node is None:
            self.watcher = EndWatcher(context, str(flat["sim.run_id"]))
            self.nodes.append(self.watcher)
        for n in self.nodes:
            self.executor.add_node(n)
        self.checkpoint()
        if not self.in_process:
            _spawn(params_path, self.tmp, self.procs, self.controller, self.flat)

    # ------------------------------------------------------------------ run
    def finished(self) -> bool:
        if self.plant is not None:
            return bool(self.plant.finished.done())
        return ((self.rec_node is not None and self.rec_node.run_complete is not None)
                or (self.watcher is not None and self.watcher.run_complete is not None))

    def loop(self, wall_timeout: float | None) -> None:
        """Spin until the plant's end (and the recorder holds it all), a dead plant, a timeout or a signal."""
        executor, procs, result, recorder = self.executor, self.procs, self.result, self.recorder
        t0 = time.monotonic()
        done_at: float | None = None
        batch = 1 if self.bus is not None and self.bus.budget else SPIN_BATCH
        while True:
            for _ in range(batch):  # checks below cost more than a callback: batch them
                executor.spin_once(timeout_sec=0.005)
            if self.stop:
                self._note_interrupt()
                break
            finished = self.finished()
            if finished and done_at is None:
                done_at = time.monotonic()
            if done_at is not None and _drained(recorder, self.plant, self.rec_node, done_at):
                break
            gone = [n for n, p in procs.items() if p.poll() is not None and n not in self.ended]
            if gone and not finished:
                for _ in range(20):  # collect what is still in flight (a plant's last events)
                    executor.spin_once(timeout_sec=0.01)
                finished = self.plant is None and self.finished()
                for exe in gone if not finished else ():
                    result.problems.append(f"process '{exe}' {exit_text(procs[exe].returncode)} before the "
                                           "end of the run")
            self.ended.update(gone)
            # A dead plant ends the run; a dead controller or injector mid-run does not: the plant's watchdog
            # handles a silent controller as an AMB failure (recorded), and the run goes on to its end.
            running = recorder is not None and recorder.stats.messages.get(TOPIC_SENSORS, 0) > 0
            if gone and not finished and ("plant" in self.ended or not running):
                break
            if wall_timeout is not None and time.monotonic() - t0 > wall_timeout:
                result.problems.append(f"wall-clock timeout after {wall_timeout:.0f} s")
                break
        for exe, proc in procs.items():  # peers that ended before being asked to (the plant: not its end)
            if exe not in self.ended and exe != "plant" and proc.poll() is not None:
                result.problems.append(f"process '{exe}' {exit_text(proc.returncode)} before the end of the run")

    # ------------------------------------------------------------------ end
    def wind_down(self) -> None:
        """Stop the nodes still running (SIGTERM: ``run_node``'s clean stop; a node still importing just
        ends, no traceback) while the recorder goes on taking what they send: a stopped plant flushes its
        record tap and says on /events how many samples it published (``plant_stopped``)."""
        if self.executor is None:
            return
        result, executor = self.result, self.executor
        stopped = not self.finished()
        if self.plant is not None and stopped:  # composed in-process: the nodes are ours to stop
            self.plant.on_signal(self.stop.name or ("the run's --timeout" if result.problems else "the run command"))
        termed: dict[str, float] = {}
        for name, p in self.procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
                termed[name] = time.monotonic()
        deadline = time.monotonic() + TERM_GRACE
        while any(p.poll() is None for p in self.procs.values()) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
            for name, t_term in termed.items():
                if name not in result.term_seconds and self.procs[name].poll() is not None:
                    result.term_seconds[name] = time.monotonic() - t_term
        for name, p in self.procs.items():
            if p.poll() is None:
                p.kill()
                p.wait()
                result.problems.append(f"process '{name}' ignored SIGTERM and was killed")
        result.exit_codes = {name: int(p.returncode) for name, p in self.procs.items()}
        rec = self.rec_node
        plant_proc = self.procs.get("plant")
        # A plant stopped cleanly says how far it got; one killed (or still importing) says nothing; one that
        # waited for a recorder that never announced itself cannot have published a sample.
        says = self.plant is not None or (plant_proc is not None and plant_proc.returncode == 0)
        if rec is not None and stopped and says and rec.ready:  # its last tap batch and plant_stopped
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline and not (rec.plant_stopped is not None
                                                       and rec.drained_upto(rec.plant_stopped)):
                executor.spin_once(timeout_sec=0.01)
        if self.plant is not None and self.plant.summary:
            result.summary = dict(self.plant.summary)
        elif rec is not None and rec.run_complete:
            result.summary = json.loads(rec.run_complete)
        elif self.watcher is not None and self.watcher.run_complete:
            result.summary = json.loads(self.watcher.run_complete)
        if result.summary:
            result.plant_samples = int(result.summary.get("steps", 0))
        elif self.plant is not None:
            result.plant_samples = int(self.plant.samples_published)
        elif rec is not None and rec.plant_stopped is not None:
            result.plant_samples = rec.plant_stopped
        if result.summary.get("timeouts"):
            result.problems.append("the plant's watchdog presumed the controller dead (controller_timeout): the "
                                   "left end went to the catcher bearing and the run went on uncontrolled")

    def started_samples(self) -> int:
        return self.recorder.stats.messages.get(TOPIC_SENSORS, 0) if self.recorder is not None else 0

    def close(self) -> None:
        """Destroy the nodes, close the bag (accounted against what the plant did), remove the temporary folder.
        An interrupted run that recorded no sample leaves no bag."""
        result = self.result
        for n in self.nodes:
            n.destroy_node()
        if self.context is not None:
            rclpy.try_shutdown(context=self.context)
        if self.recorder is not None:
            self.recorder.set_metadata("run_problems", json.dumps(result.problems))  # a dead peer, a signal, ...
            # the plant's end-of-run summary, or (stopped early) the samples it said it published
            basis = result.summary or ({"steps": result.plant_samples} if result.plant_samples is not None else None)
            result.problems += self.recorder.close(basis, self.flat, interrupted=result.interrupted)
            if result.interrupted and self.created_bag and self.started_samples() == 0 and self.bag is not None:
                shutil.rmtree(self.bag, ignore_errors=True)  # nothing recorded: no bag
                for d in self.new_dirs:
                    with contextlib.suppress(OSError):
                        d.rmdir()
                result.bag = None
        if self.tmp is not None:
            result.logs = {p.stem: p.read_text(errors="replace") for p in self.tmp.glob("*.log")}
            if result.bag is not None and result.bag.exists():
                shutil.copy(self.tmp / "params.yaml", result.bag / "params.yaml")
                for p in self.tmp.glob("*.log"):
                    shutil.copy(p, result.bag / p.name)
            shutil.rmtree(self.tmp, ignore_errors=True)
        if not result.summary and not result.problems:
            result.problems.append("the plant did not report the end of the run")


def run_graph(cfg: RunConfig, scenario: str, bag: Path | None, in_process: bool = False, *,
              controller: Sequence[str] | None = None, domain: int | None = None, quiet: bool = False,
              **options: Any) -> RunResult:
    """Run one scenario configuration in a ROS domain of its own (``domain``, else ``ROS_DOMAIN_ID`` if set,
    else one reserved for the run: :mod:`ntzcb_sil.run.domains`) with a fresh run identity (``sim.run_id``);
    record to ``bag`` (None: no bag). ``options`` are :func:`_run_graph`'s (storage, wall_timeout, intra, ...).

    The domain is printed (unless ``quiet``), in the bag's metadata and ``RunResult.domain``; a bad
    ``ROS_DOMAIN_ID``/``domain`` is a ``ConfigError``, no free domain a ``DomainError``, both before any file
    exists. A run refused by, or disturbed by, another graph in its domain has that in its problems.

    ``controller``: the argv of a user's controller command, started instead of ours (cross-process only:
    with ``in_process`` a ``ConfigError`` naming ``--controller``; one that cannot be started, too), before
    anything exists; its law is not checked for stability.
    """
    if controller is not None:
        controller = checked_controller(controller, in_process)
    dom = reserve(domain)
    # A domain reserved for the run was empty when reserved: the plant need not wait for others' discovery.
    wait = {"sim.discovery_wait": 0.0} if dom.exclusive and cfg.sim.discovery_wait == DISCOVERY_WAIT else {}
    old = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(dom.id)  # for rclpy.init here and the node processes (inherited)
    try:
        cfg = validate({**cfg.flat, "sim.run_id": secrets.token_hex(6), **wait}, source="run")
        if not quiet:
            print(f"  {dom.describe()}", flush=True)
            if controller is not None:
                print(f"  controller: {shlex.join(controller)} (external: its stability is not checked, we do not "
                      "know its law)", flush=True)
        res = _run_graph(cfg, scenario, bag, in_process, quiet=quiet, controller=controller, **options)
    finally:
        if old is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = old
        dom.release()
    res.domain, res.run_id = dom.id, cfg.sim.run_id
    foreign = list(res.summary.get("foreign") or [])
    if res.summary.get("stopped") == REFUSED:
        res.problems.append(f"the run was refused before its first sample (ROS domain {dom.id}): "
                            f"{foreign[0] if foreign else 'another graph in the domain'}")
    elif foreign:
        res.problems.append(f"the run was disturbed by another graph in ROS domain {dom.id} (its messages were "
                            f"ignored, this run's trajectory is its own): {'; '.join(foreign[:3])}")
    return res


def _run_graph(cfg: RunConfig, scenario: str, bag: Path | None, in_process: bool = False, storage: str = "mcap",
              wall_timeout: float | None = None, quiet: bool = False, intra: bool = True,
              stop: StopFlag | None = None, controller: Sequence[str] | None = None) -> RunResult:
    """Run one scenario configuration; record to ``bag`` (None: no bag). Returns the result.

    In-process, the loop topics travel over the intra-process bus (``intra=True``, the default) or, with
    ``intra=False``, over DDS between the composed nodes. SIGINT/SIGTERM at any moment (``stop``: the
    caller's flag, else one installed here) end the run in order: the nodes are stopped, what they still send
    is recorded, the bag is closed marked interrupted (removed if it holds no sample), the temporary folder
    is removed, and ``result.interrupted`` says so.
    """
    apply_ros_env_defaults()
    flat = dict(cfg.flat)
    # The recorder takes the loop messages from the plant's record tap (/plant/tap), not as one more reader
    # of every sample: the controller is the only sensor subscriber the plant waits for.
    flat["sim.min_subscribers"] = 1
    flat["sim.wait_for_recorder"] = bag is not None
    flat["sim.record_tap"] = bag is not None
    meta = {"scenario": scenario, "version": project_version(), "time_mode": cfg.sim.time_mode,
            "rate_hz": str(cfg.pid.rate_hz), "in_process": str(in_process),
            "parameters": json.dumps(flat, sort_keys=True), "failures": json.dumps(cfg.failures()),
            "seed": str(cfg.plant.sensor.seed),
            "run_id": cfg.sim.run_id, "ros_domain_id": os.environ.get("ROS_DOMAIN_ID", "0")}
    if controller is not None:  # a user's controller: recorded; its law is not ours to check
        meta.update({"controller": "external", "controller_command": shlex.join(controller)})
    else:
        preflight(cfg)  # an unstable loop (unless controller.force) is a ConfigError before any file exists
    with contextlib.nullcontext(stop) if stop is not None else StopFlag() as flag:
        run = _Run(cfg, flat, bag, in_process, intra, flag, controller)
        try:
            run.start(meta, storage)
            run.loop(wall_timeout)
        except _Interrupted:
            pass
        finally:
            try:
                run.wind_down()
            finally:
                run.close()
    return run.result


def _drained(recorder: BagRecorder | None, plant: Any, rec_node: RecorderNode | None, done_at: float) -> bool:
    """After the plant's end, wait (up to 2 s) until the recorder holds all the plant published/received."""
    if recorder is None or rec_node is None:
        return True
    if time.monotonic() - done_at > 2.0:
        return True
    summary = plant.summary if plant is not None else json.loads(rec_node.run_complete or "{}")
    return rec_node.drained(summary)


def loop_cpus() -> set[int] | None:
    """CPUs for the two ends of the lockstep loop (plant, controller): one shared core.

    Cross-core wake-ups are slow on these VMs; with both ends on one core a round trip costs about half
    (measured by ``ntzcb-sil bench``). ``NTZCB_LOOP_CPU=none`` disables the pinning, ``NTZCB_LOOP_CPU=N``
    picks core N; the default is the last core when there are at least two.
    """
    choice = os.environ.get("NTZCB_LOOP_CPU", "auto")
    avail = sorted(os.sched_getaffinity(0))
    if choice == "none" or len(avail) < 2:
        return None
    if choice == "auto":
        return {avail[-1]}
    return {int(choice)}


def _child_setup(cpus: set[int] | None) -> None:
    """In the child before exec: SIGTERM when the run command dies (even by SIGKILL); CPU placement."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    if cpus:
        os.sched_setaffinity(0, cpus)


PR_SET_PDEATHSIG = 1
TERM_GRACE = 10.0  # [wall s] a node process SIGTERMed at the end of a run has this long to exit, then SIGKILL


def _spawn(params_path: Path, logdir: Path, procs: dict[str, subprocess.Popen[bytes]],
           controller: Sequence[str] | None = None, flat: dict[str, Value] | None = None) -> None:
    """Start the node executables into ``procs``, each in a process group of its own: a Ctrl-C at the
    terminal reaches the run command only, which stops them in order (:meth:`_Run.wind_down`).
    ``controller``: a user's argv started in place of ours (same ROS arguments, log, pinning and process
    group; the environment of :func:`~ntzcb_sil.run.external.controller_env` besides)."""
    env = dict(os.environ)
    cpus = loop_cpus()
    for pkg, exe in EXECUTABLES:
        argv = process_argv([str(Path(get_package_prefix(pkg)) / "lib" / pkg / exe)], params_path)
        env_exe = env
        if exe == "controller" and controller is not None:  # a user's, in place of ours
            argv = process_argv(controller, params_path)
            env_exe = {**env, **controller_env(flat or {}, params_path)}
        log = open(logdir / f"{exe}.log", "wb")
        pin = cpus if cpus is not None and exe in ("plant", "controller") else None
        try:
            procs[exe] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env_exe, process_group=0,
                                          preexec_fn=functools.partial(_child_setup, pin))
        except OSError as e:  # checked before the run (controller_argv); gone or changed since
            log.write(f"cannot start {shlex.join(argv)}: {e}\n".encode())
            raise ConfigError(OPTION, shlex.join(argv), f"could not be started ({e})", "command line") from None
        finally:
            log.close()


def exit_text(code: int) -> str:
    """How a peer process ended, for the run's problem list."""
    if code < 0:
        return f"was killed by {signal.Signals(-code).name}"
    if code == 0:
        return "exited (code 0: stopped by SIGINT/SIGTERM?)"
    if code == 2:
        return "exited with code 2 (bad configuration: see its log)"
    if code == 1:
        return "exited with code 1 (refused or disturbed by another graph in its domain, or crashed: see its log)"
    return f"exited with code {code} (crashed: see its log)"


def default_bag_dir(scenario: str) -> Path:
    root = Path(os.environ.get("NTZCB_BAG_ROOT", Path.cwd() / "bags"))
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = root / f"{scenario}-{stamp}"
    path, i = base, 1
    while path.exists():
        i += 1
        path = Path(f"{base}-{i}")
    return path


def main_print(result: RunResult, out: Any = sys.stdout) -> None:
    s = result.summary
    print(f"steps {s.get('steps')}  simulated {s.get('sim_time', 0):.4f} s  wall {s.get('wall_time', 0):.2f} s  "
          f"real-time factor {s.get('real_time_factor', 0):.3f}  stopped: {s.get('stopped')}", file=out)
    line = pacing_line(s)
    if line:
        print(line, file=out)


def pacing_line(s: dict[str, Any]) -> str:
    """A realtime run's pacing (its summary's ``lateness_us``, ``overruns`` of ``periods``, ``command_age_us``),
    or "" for the other modes."""
    late, age = s.get("lateness_us"), s.get("command_age_us") or {}
    if not late:
        return ""
    n, periods = int(s.get("overruns", 0)), int(s.get("periods", 0))
    share = 100.0 * n / periods if periods else 0.0
    text = (f"lateness p50/p99/max {late['p50']:.1f}/{late['p99']:.1f}/{late['max']:.1f} µs, overruns {n:,} of "
            f"{periods:,} ({share:.2f} %; released > {s.get('overrun_us', 0):.0f} µs late")
    whole = (s.get("late_from") or {}).get("1 dt")
    text += f"; {whole:,} a period or more)" if whole is not None else ")"
    if age:
        text += f", command age p50/p99 {age['p50']:.1f}/{age['p99']:.1f} µs"
    return text
