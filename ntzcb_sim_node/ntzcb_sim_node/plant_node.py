"""Plant node: a thin rclpy adapter over :class:`~ntzcb_sim_node.core.loop.PlantLoop`.

Publishes ``/sensors/displacement`` (RotorDisplacement, stamped with simulation time), ``/plant/state``
(every ``sim.state_decimation`` samples), ``/clock`` and plant-side ``/events``; subscribes to
``/amb/command`` and to the injector's ``/events``. With ``sim.record_tap`` it also sends every loop
message it published or received, in batches, on ``/plant/tap`` for the recorder (:mod:`.tap`).

Time modes (``sim.time_mode``):

* ``lockstep``: publish sample k, wait for the command answering k, integrate [k, k+1), repeat.
  Deterministic; as fast as the graph allows. A command not arriving within ``sim.command_timeout``
  wall seconds is a dead controller: a ``controller_timeout`` event, a left-AMB failure (the catcher takes
  over) and the run goes on holding the last command.
* ``realtime``: lockstep, never ahead of the wall clock: sample k is released at ``t0 + k dt`` by a
  :class:`~ntzcb_sim_node.core.pacing.Pacer` (sleep to ``sim.spin_margin`` before the deadline, spin the
  rest; a late sample goes at once). ``t0`` is the release of sample 0, moved later by as much as the first
  round trip (the loop's start-up: first messages, the controller's first call; 1-10 ms in-process here)
  exceeds a period (``schedule_start_us`` in the summary), so that the start-up is not counted as lateness
  of the periods after it. Reports the real-time factor, the lateness of each release (p50, p99,
  max [µs]), the overruns (released more than a tenth of a period late) and the command age (sample
  published to its command received, p50, p99, max [µs]).
* ``free``: a wall-clock timer integrates one period per tick with the latest command held; reports period
  jitter and command age. A newest command older than ``sim.max_command_age`` samples (or no command at all
  within ``sim.command_timeout`` wall seconds of the start) is a dead controller, handled as in lockstep.

Commands that answer no pending sample (lockstep: ``seq`` != the sample waited for; free: not newer than
the latest one, or for a sample not yet published) are ignored and counted as ``stale_command`` events;
a stamp that is not the one of sample ``seq`` raises ``bad_stamp`` (the command is used: ``seq`` decides).
Both are rate-limited like the core's ``bad_command``/``absurd_command`` (:data:`.loop.REPORT_EVERY`).
Stopped by SIGINT/SIGTERM before the end, the plant publishes a ``plant_stopped`` event.

Other graphs in the domain (:mod:`.ros.foreign`): the plant takes only commands and events of its own run
(``sim.run_id`` in ``header.frame_id``; others are ``foreign_message``, ignored and not recorded) and counts
the publishers of ``/sensors/displacement`` and ``/amb/command`` (one each). Anything foreign seen before the
first sample refuses the run (``stopped: refused``, a ``foreign_participant`` event, exit code 1); later, it is
reported and the run ends disturbed (the summary's ``foreign``, exit code 1).
"""

from __future__ import annotations

import gc
import json
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from msgs_config.msg import CoilCurrentCommand, ContactState, FailureEvent, PlantState, RecordBatch, RotorDisplacement
from ntzcb_sim_node.core.config import PLANT_SCHEMA, PlantConfig, validate_plant
from ntzcb_sim_node.core.faults import FailureSpec, check_failure
from ntzcb_sim_node.core.kernel import O_AMB, O_FMAG, O_FX, O_PY, O_XA, O_YA
from ntzcb_sim_node.core.loop import PlantLoop, Sample
from ntzcb_sim_node.core.pacing import DurationHistogram, Pacer
from ntzcb_sim_node.core.plant import warm_up
from ntzcb_sim_node.ros.contacts_wire import encode_contacts
from ntzcb_sim_node.ros.foreign import FOREIGN_MESSAGE, FOREIGN_PARTICIPANT, GRAPH_PERIOD, REFUSED, GraphWatch
from ntzcb_sim_node.ros.intra import DdsMirror, IntraBus
from ntzcb_sim_node.ros.roll import EventRoll
from ntzcb_sim_node.ros.tap import RecordTap
from ntzcb_sim_node.ros.util import (
    EVENT_QOS,
    LOOP_QOS,
    TAP_QOS,
    TAP_TOPICS,
    TOPIC_CLOCK,
    TOPIC_COMMAND,
    TOPIC_CONTACTS,
    TOPIC_EVENTS,
    TOPIC_SENSORS,
    TOPIC_STATE,
    TOPIC_TAP,
    load_config,
    run_node,
    sim_stamp,
)
from ntzcb_sim_node.ros.wire import LoopWire, encode_clock

TAP_PERIOD = 0.1  # [wall s] the tap also sends what is pending at least this often (slow or stalled runs)
SILENT_CHUNK = 1000  # samples integrated per callback while the controller is silent (stalled or dead)
REFUSE_LINGER = 2.0  # [wall s] a refusing plant waits this long at most for the readers of its run_complete
PLANT_PREFIXES = ("rotor.", "amb.", "ntzcb.", "sensor.", "catcher.", "conventional_cb.", "sim.", "controller.")


def event_msg(spec: FailureSpec, stamp: Any, run_id: str = "") -> FailureEvent:
    msg = FailureEvent()
    msg.header.stamp = stamp
    msg.header.frame_id = run_id  # the run's identity (ros/foreign.py)
    msg.id, msg.kind, msg.target = spec.id, spec.kind, spec.target
    msg.t_apply, msg.duration, msg.value = spec.t_apply, spec.duration, spec.value
    msg.source, msg.detail = spec.source, spec.detail
    return msg


class PlantNode(Node):
    """The plant. ``finished`` completes when the run ends (duration reached or a terminal event)."""

    def __init__(self, context: Context | None = None, overrides: list[Parameter] | None = None,
                 name: str = "plant", bus: IntraBus | None = None) -> None:
        super().__init__(name, context=context, parameter_overrides=overrides or [])
        self.cfg: PlantConfig = load_config(self, PLANT_SCHEMA, PLANT_PREFIXES, validate_plant)
        self.loop = PlantLoop(self.cfg, schedule=False)  # the schedule arrives from the injector
        self.rate = self.cfg.rate_hz
        self.dt = 1.0 / self.rate
        self.mode = self.cfg.sim.time_mode
        self.finished: Future = Future()
        self.summary: dict[str, Any] = {}
        self.run_id = self.cfg.sim.run_id
        self.wire = LoopWire(self.run_id)  # encodes with, and decodes only, this run's identity (ros/foreign.py)
        self.foreign: list[str] = []  # what was seen of other graphs (ros/foreign.py), in the summary
        self.exit_code = 0  # of the plant executable (run_node): 1 when the run was refused or disturbed
        self._refused = ""

        self.pub_sensors = self.create_publisher(RotorDisplacement, TOPIC_SENSORS, LOOP_QOS)
        self.pub_state = self.create_publisher(PlantState, TOPIC_STATE, LOOP_QOS)
        self.pub_clock = self.create_publisher(Clock, TOPIC_CLOCK, LOOP_QOS)
        self.pub_contacts = self.create_publisher(ContactState, TOPIC_CONTACTS, LOOP_QOS)
        self.pub_events = self.create_publisher(FailureEvent, TOPIC_EVENTS, EVENT_QOS)
        self.create_subscription(FailureEvent, TOPIC_EVENTS, self._on_event, EVENT_QOS)
        self.bus = bus
        self._send_sensor: Callable[[bytes], None] = self.pub_sensors.publish
        self._send_clock: Callable[[bytes], None] = self.pub_clock.publish
        self._send_state: Callable[[bytes], None] = self.pub_state.publish
        self._send_contacts: Callable[[bytes], None] = self.pub_contacts.publish
        if bus is None:
            self.create_subscription(CoilCurrentCommand, TOPIC_COMMAND, self._on_command, LOOP_QOS, raw=True)
        else:  # composed in-process: the loop runs over the intra-process bus, DDS only for outside observers
            bus.attach(self)
            bus.subscribe(TOPIC_COMMAND, self._on_command)
            self._send_sensor = self._fan_out(TOPIC_SENSORS, self.pub_sensors)
            self._send_clock = self._fan_out(TOPIC_CLOCK, self.pub_clock)
            self._send_state = self._fan_out(TOPIC_STATE, self.pub_state)
            self._send_contacts = self._fan_out(TOPIC_CONTACTS, self.pub_contacts)
        self.tap: RecordTap | None = None
        if self.cfg.sim.record_tap:
            self._setup_tap(bus)

        self._period_ns = 1e9 / self.rate
        # The start chain (ros/roll.py): the run starts once the plant holds the markers (and the events before
        # them) of every peer it expects: the injector's armed schedule, the recorder's recorder_ready, and the
        # controller's controller_ready (it says when its command publisher reaches sim.min_subscribers and it
        # holds the schedule, so no early command or event is lost to a late match).
        self.roll = EventRoll()
        self._peers = tuple(p for p, wanted in (("injector", self.cfg.sim.wait_for_injector),
                                                ("controller", self.mode != "free"),
                                                ("recorder", self.cfg.sim.wait_for_recorder)) if wanted)
        self._started = False
        self._waiting_since = 0.0
        self._controller_dead = False
        self._latest_cmd: np.ndarray | None = None
        self._latest_cmd_seq = -1
        self.stats: dict[str, Any] = {"stale_commands": 0, "timeouts": 0, "overruns": 0, "commands": 0,
                                     "contacts": 0}
        self.samples_published = 0  # /sensors/displacement messages sent (plant_stopped says how many)
        self._halted = False  # stopped by a signal (on_signal)
        self._t_start_wall = time.monotonic()
        self._t0_run = 0.0
        self._periods: list[float] = []
        # realtime: the pacer, and the age of each command when it arrives (from its sample's publication)
        self._pacer = Pacer(self.dt, margin=self.cfg.sim.spin_margin) if self.mode == "realtime" else None
        self._command_age = DurationHistogram()
        self._t_sample = 0.0
        self._t0_pacer = 0.0
        self._ages: list[int] = []
        self._start_timer = self.create_timer(0.01, self._try_start)
        self.graph = GraphWatch(self, {TOPIC_SENSORS: 1, TOPIC_COMMAND: 1})  # this plant, its controller
        self._graph_timer = self.create_timer(GRAPH_PERIOD, self._check_graph)
        self._watchdog = self.create_timer(0.05, self._check_watchdog) if self.mode != "free" else None
        self._free_timer: Any = None
        self._resume: Any = None  # one-shot timer continuing a silent stretch (_publish_next)
        self._last_tick = 0.0
        # Compile/load the numba kernels now, not inside the timed run. The first start after an install
        # (a new cache location, e.g. a colcon install: docs/colcon.md) compiles them: say so, it takes ~20 s.
        timer = threading.Timer(2.0, lambda: self.get_logger().info(
            "compiling the numba kernels (first start after an install or a kernel change, ~20 s; "
            "later starts load them from the cache)"))
        timer.start()
        warm = warm_up()
        timer.cancel()
        self.get_logger().info(f"plant ready ({self.mode}, {self.rate:g} Hz, {self.cfg.sim.initial_support}, "
                               f"kernels {warm:.1f} s); waiting for the controller")

    def _fan_out(self, topic: str, publisher: Any) -> Callable[[bytes], None]:
        assert self.bus is not None
        bus, mirror = self.bus, DdsMirror(self, publisher)

        def send(raw: bytes) -> None:
            bus.publish(topic, raw)
            mirror.publish(raw)
        return send

    def _setup_tap(self, bus: IntraBus | None) -> None:
        """Every loop message also goes into the record tap (tap.py), sent every sim.tap_batch samples."""
        tap = self.tap = RecordTap(TAP_TOPICS, self.run_id)
        self.pub_tap = self.create_publisher(RecordBatch, TOPIC_TAP, TAP_QOS)
        self._send_tap: Callable[[bytes], None] = (self.pub_tap.publish if bus is None
                                                   else lambda raw: bus.publish(TOPIC_TAP, raw))
        self._tap_command = tap.adder(1)

        def tapped(index: int, send: Callable[[bytes], None]) -> Callable[[bytes], None]:
            add = tap.adder(index)

            def send_and_tap(raw: bytes) -> None:
                send(raw)
                add(raw)
            return send_and_tap
        self._send_sensor = tapped(0, self._send_sensor)
        self._send_state = tapped(2, self._send_state)
        self._send_clock = tapped(3, self._send_clock)
        self._send_contacts = tapped(4, self._send_contacts)
        self.create_timer(TAP_PERIOD, self._flush_tap)

    def _flush_tap(self) -> None:
        if self.tap is not None and len(self.tap):
            raw = self.tap.take(round(self.loop.k * self._period_ns))
            assert raw is not None
            self._send_tap(raw)

    # ---------------------------------------------------------------- start
    def _try_start(self) -> None:
        waited = time.monotonic() - self._t_start_wall
        if waited < self.cfg.sim.discovery_wait:  # others already in the domain are found first (ros/foreign.py)
            return
        n_sub = self.pub_sensors.get_subscription_count()
        if self.bus is not None:
            n_sub += self.bus.subscribers(TOPIC_SENSORS)
        lacking = self.roll.lacking(self._peers)
        ready = n_sub >= self.cfg.sim.min_subscribers and not lacking
        if not ready and waited < self.cfg.sim.start_timeout:
            return
        if not ready:
            self.get_logger().warning(
                f"starting after {waited:.1f} s without all peers (sensor subscribers {n_sub}, "
                f"not announced: {', '.join(lacking) or 'none'})")
        self._check_graph()  # another graph's publishers seen now: refused (ros/foreign.py)
        if self._refused or self.graph.pending:  # pending: an excess of publishers whose nodes are not named yet
            return
        self._start_timer.cancel()
        self._started = True
        gc.freeze()  # set-up objects (nodes, numba, numpy) leave the collector: no long gen-2 pause mid-loop
        self._t0_run = time.monotonic()
        if self._pacer is not None:
            self._t0_pacer = self._pacer.start()  # sample 0's deadline: now (its clock is time.monotonic's here)
        self.get_logger().info(f"run starts: mode={self.mode} rate={self.rate:g} Hz duration={self.cfg.sim.duration} s")
        if self.mode == "free":
            self._last_tick = time.monotonic()
            self._publish_sample(self.loop.sample())
            self._free_timer = self.create_timer(self.dt, self._free_tick)
        else:
            self._publish_next()

    # ---------------------------------------------------------------- events
    def _on_event(self, msg: FailureEvent) -> None:
        if msg.header.frame_id != self.run_id:  # another run's event: never applied (ros/foreign.py)
            self._foreign_message(TOPIC_EVENTS, f"event {msg.kind!r} from {msg.source!r}")
            return
        if msg.source == "plant":
            return
        self.roll.note(msg.kind, msg.source, msg.value)
        if msg.kind in ("armed", "recorder_ready", "controller_ready"):
            return
        if msg.kind in (FOREIGN_PARTICIPANT, FOREIGN_MESSAGE):  # a peer of this run saw another graph
            self._disturbed(f"{msg.source}: {msg.detail}", publish=False)
            return
        reason = check_failure(msg.kind, msg.target, msg.duration, msg.value)
        if reason:
            self._publish_events([self.loop.plant_event("rejected_event", f"event {msg.id}: {reason}")])
            return
        self.loop.faults.schedule(FailureSpec(msg.kind, msg.target, msg.t_apply, msg.duration, msg.value,
                                              id=msg.id, source=msg.source, detail=msg.detail))

    def _publish_events(self, events: list[FailureSpec], applied: bool = False) -> None:
        stamp = sim_stamp(self.loop.k, self.rate)
        for spec in events:
            if applied:  # acknowledge an injector event as applied by the plant at this sample
                spec = FailureSpec(spec.kind, spec.target, self.loop.t, spec.duration, spec.value,
                                   id=spec.id, source="plant", detail=f"applied (from {spec.source})"
                                   + (f": {spec.detail}" if spec.detail else ""))
            self.roll.note(spec.kind, "plant")
            self.pub_events.publish(event_msg(spec, stamp, self.run_id))

    # ---------------------------------------------------------------- loop
    def _publish_sample(self, s: Sample) -> None:
        if s.events:
            self._publish_events(s.events, applied=True)
        ns = round(s.k * self._period_ns)
        if s.k % self.cfg.sim.clock_decimation == 0:
            self._send_clock(encode_clock(ns))
        xb, yb, xs, ys = s.y.tolist()
        if self._pacer is not None:
            self._t_sample = self._pacer.clock()
        self._send_sensor(self.wire.encode_sensor(ns, s.k, xb, yb, xs, ys, *s.valid))
        self.samples_published += 1
        if s.k % self.cfg.sim.state_decimation == 0:
            self._send_state(self._state_raw(round(s.k * 1e9 / self.rate), s.k))  # the stamp of sim_stamp()
        if self.loop.contacts_due:  # every sample of the event windows (docs/catch.md §1)
            c = self.loop.plant.contact_sample()
            self._send_contacts(encode_contacts(ns, self.run_id, s.k, c.normal.tolist(), c.peak.tolist(),
                                                c.friction.tolist(), c.msp_position.tolist(), c.msp_velocity.tolist(),
                                                c.race_speed, c.energy))
            self.stats["contacts"] += 1
        if self.tap is not None and (s.k + 1) % self.cfg.sim.tap_batch == 0:
            self._flush_tap()
        self._waiting_since = time.monotonic()

    def _publish_next(self) -> None:
        """Publish samples; integrate straight on through samples in which the controller is silent.

        A silent stretch is integrated in chunks of ``SILENT_CHUNK`` samples, each one executor callback, so
        signals, services and events are still served while a dead controller's run goes on."""
        for _ in range(SILENT_CHUNK):
            if self.loop.done:
                self._finish()
                return
            s = self.loop.sample()
            self._publish_sample(s)
            if not (self._controller_dead or self.loop.faults.controller_silent(s.k)):
                return  # wait for the command answering sample k
            self._advance(None)
        if self._resume is None:
            self._resume = self.create_timer(0.0, self._resume_silent)
        else:
            self._resume.reset()

    def _resume_silent(self) -> None:
        assert self._resume is not None
        self._resume.cancel()
        self._publish_next()

    def _advance(self, u: np.ndarray | None) -> None:
        events = self.loop.advance(u)
        if events:
            self._publish_events(events)
        if self._pacer is not None:  # realtime: sample k goes out at t0 + k dt, not before
            if self.loop.k == 1:  # the first round trip is the loop's start-up: the schedule starts after it
                self._pacer.start(max(self._pacer.t0, self._pacer.clock() - self.dt))
            self._pacer.wait(self.loop.k)

    def _on_command(self, raw: bytes) -> None:
        if self._halted:
            return
        got = self.wire.decode_command(raw)
        if got is None:  # another run's command: never integrated, never recorded (ros/foreign.py)
            self._foreign_message(TOPIC_COMMAND, "command")
            return
        self.stats["commands"] += 1
        if self.tap is not None:
            self._tap_command(raw)
        ns, seq, currents, _left = got
        u = np.array(currents)
        if self.mode == "free":
            if seq <= self._latest_cmd_seq or seq > self.loop.k:
                self._stale_command(seq)
                return
            self._latest_cmd, self._latest_cmd_seq = u, seq
            return
        if not self._started or seq != self.loop.k or self.loop.done:
            self._stale_command(seq)
            return
        if self._pacer is not None:
            self._command_age.add(self._pacer.clock() - self._t_sample)
        if ns != round(seq * self._period_ns):
            self._bad_stamp(seq, ns)
        self._advance(u)
        self._publish_next()

    def _foreign_message(self, topic: str, what: str) -> None:
        self._disturbed(f"{topic}: {what} of another run ignored (its frame_id is not this run's sim.run_id "
                        f"{self.run_id!r})", FOREIGN_MESSAGE)

    def _check_graph(self) -> None:
        if not self.finished.done():
            for line in self.graph.check():
                self._disturbed(line)

    def _disturbed(self, line: str, kind: str = FOREIGN_PARTICIPANT, publish: bool = True) -> None:
        """Another graph seen (ros/foreign.py): before the first sample the run is refused; later it is
        reported (an event; foreign messages rate-limited) and the run ends disturbed."""
        if self.finished.done():
            return
        new = line not in self.foreign
        if new and len(self.foreign) < 20:
            self.foreign.append(line)
        self.exit_code = 1
        if publish:
            events = self.loop.report(kind, line) if kind == FOREIGN_MESSAGE else [self.loop.plant_event(kind, line)]
            if events:
                self._publish_events(events)
        if not self._started:
            self._refused = line
            self._start_timer.cancel()
            self._t0_run = time.monotonic()
            self.get_logger().error(f"refusing to start: {line}")
            self._finish()
        elif new:
            self.get_logger().error(f"run disturbed: {line}")

    def _stale_command(self, seq: int) -> None:
        self.stats["stale_commands"] += 1
        state = "not started" if not self._started else "ended" if self.loop.done else f"at sample {self.loop.k}"
        what = "waited for" if self.mode != "free" else f"newest command so far {self._latest_cmd_seq}"
        events = self.loop.report("stale_command", f"command for sample {seq} ignored (run {state}; "
                                  f"{what}): late, duplicate or out of order", value=float(seq))
        if events:
            self._publish_events(events)

    def _bad_stamp(self, seq: int, ns: int) -> None:
        events = self.loop.report("bad_stamp", f"command for sample {seq} stamped {ns} ns, not "
                                  f"{round(seq * self._period_ns)} ns: used (seq decides)", value=float(seq))
        if events:
            self._publish_events(events)

    def _presume_controller_dead(self, why: str) -> None:
        """Watchdog reaction: the controller is dead; the catcher bearing takes the left end (an AMB failure)."""
        self.stats["timeouts"] += 1
        self._controller_dead = True
        detail = f"{why}: controller presumed dead; left end handed to the catcher bearing"
        self.get_logger().error(detail)
        self._publish_events([self.loop.plant_event("controller_timeout", detail)])
        self.loop.faults.schedule(FailureSpec("left_amb_failure", "left", self.loop.t, id=self.loop.k + 2_000_000,
                                              source="plant", detail="watchdog: controller presumed dead"))

    def _check_watchdog(self) -> None:
        if not self._started or self._controller_dead or self.loop.done:
            return
        if time.monotonic() - self._waiting_since <= self.cfg.sim.command_timeout:
            return
        self._presume_controller_dead(f"no command for sample {self.loop.k} within {self.cfg.sim.command_timeout} s")
        self._advance(None)
        self._publish_next()

    def _free_tick(self) -> None:
        now = time.monotonic()
        self._periods.append(now - self._last_tick)
        self._last_tick = now
        age = self.loop.k - self._latest_cmd_seq
        if self._latest_cmd_seq >= 0:
            self._ages.append(age)
            if age > self.cfg.sim.max_command_age and not self._controller_dead:
                self._presume_controller_dead(f"newest command {age} samples old at sample {self.loop.k} "
                                              f"(sim.max_command_age {self.cfg.sim.max_command_age})")
        elif now - self._t0_run > self.cfg.sim.command_timeout and not self._controller_dead:
            self._presume_controller_dead(f"no command at all within {self.cfg.sim.command_timeout} s")
        self._advance(self._latest_cmd)
        if self.loop.done:
            self._finish()
            return
        self._publish_sample(self.loop.sample())

    def _state_raw(self, ns: int, k: int) -> bytes:
        """The PlantState of sample ``k`` (stamp ``ns``), hand-packed (ros/wire.py: the bytes rclpy writes)."""
        p = self.loop.plant
        o = p.output_vector().tolist()  # kernel.O_* layout
        x = p.state.tolist()
        sup = p.support
        conventional = self.cfg.plant.conventional
        if sup.left_amb:
            mode = PlantState.MODE_LEVITATED
        elif conventional:  # the left end on the conventional catcher bearing (no magnet to wait for)
            mode = PlantState.MODE_NTZCB
        elif sup.magnet and x[12] > 0.99:
            mode = PlantState.MODE_NTZCB
        elif sup.magnet:
            mode = PlantState.MODE_TRANSITION
        else:
            mode = PlantState.MODE_UNSUPPORTED
        values = (x[0:8] + p.true_measurement().tolist()  # q, q_dot; xb, yb, xs, ys
                  + o[O_XA:O_YA + 1]  # xa, ya
                  + ([0.0] * 4 if conventional else x[8:12])  # xp1, xp2, vp1, vp2 (the race: /plant/contacts)
                  + o[O_FX:O_PY + 4]  # contact forces x, y; penetrations x, y
                  + [o[O_FMAG]] + o[O_AMB:O_AMB + 4]  # magnet force (MSP 1), AMB forces
                  + p.applied_command.tolist() + [x[14] * 60.0 / (2.0 * np.pi)])  # currents, speed_rpm
        return self.wire.encode_state(ns, k, mode, sup.left_amb, sup.right_amb, sup.magnet, values)

    # ---------------------------------------------------------------- end
    def _finish(self) -> None:
        if self.finished.done():
            return
        wall = time.monotonic() - self._t0_run
        sim_t = self.loop.t
        self.summary = {
            "steps": self.loop.k, "sim_time": sim_t, "wall_time": wall,
            "real_time_factor": sim_t / wall if wall > 0 else float("inf"),
            "stopped": REFUSED if self._refused else self.loop.stopped or "duration", **self.stats,
            "problems": dict(self.loop.problems.counts),
            "foreign": list(self.foreign),  # other graphs seen (ros/foreign.py): the run was refused or disturbed
            # every event of the run the plant knows of, by publisher (its run_complete included): the
            # recorder's accounting checks the bag holds them all (ros/roll.py)
            "events": {**self.roll.counts, "plant": self.roll.counts.get("plant", 0) + 1},
        }
        if self._periods:
            per = np.array(self._periods[1:] or self._periods)
            self.summary["period_jitter_us"] = {
                "p50": float(np.percentile(np.abs(per - self.dt), 50) * 1e6),
                "p99": float(np.percentile(np.abs(per - self.dt), 99) * 1e6),
                "max": float(np.max(np.abs(per - self.dt)) * 1e6),
            }
            self.summary["overruns"] = int(np.sum(per > 1.5 * self.dt))
        if self._pacer is not None:  # realtime: lateness_us, overruns, periods, overrun_us; command_age_us
            self.summary.update(self._pacer.summary())
            # how much later than sample 0's release the schedule t0 + k dt started (the first round trip)
            self.summary["schedule_start_us"] = (self._pacer.t0 - self._t0_pacer) * 1e6
            self.summary["command_age_us"] = self._command_age.summary_us()
        if self._ages:
            ages = np.array(self._ages)
            self.summary["command_age_samples"] = {"p50": float(np.percentile(ages, 50)), "max": int(ages.max())}
        if self._free_timer is not None:
            self._free_timer.cancel()
        self._flush_tap()  # before run_complete: a recorder that has the summary then finds all samples
        self._publish_events([self.loop.plant_event("run_complete", json.dumps(self.summary))])
        self.get_logger().info(f"run complete: {self.summary}")
        self.finished.set_result(self.summary)


    def on_signal(self, signame: str) -> None:
        """Stopped by SIGINT/SIGTERM (``run_node``): record it on /events unless the run had ended.

        The ``plant_stopped`` event's ``value`` is the number of samples published (``seq`` 0 .. value-1), so
        a recorder can say what its bag lacks against what the plant did (it comes after the last tap batch)."""
        if self.finished.done() or self._halted:
            return
        self._halted = True  # composed in-process the executor goes on: nothing is started or answered any more
        for timer in (self._start_timer, self._watchdog, self._free_timer, self._resume):
            if timer is not None:
                timer.cancel()
        n = self.samples_published
        detail = (f"plant stopped by {signame} at sample {self.loop.k} (t={self.loop.t:.6f} s) before the end "
                  f"of the run: {n} samples published, {self.stats['commands']} commands received"
                  if self._started else f"plant stopped by {signame} before the run started: no sample published")
        self.get_logger().warning(detail)
        self._flush_tap()
        self._publish_events([self.loop.plant_event("plant_stopped", detail, value=float(n))])

    def close(self) -> None:
        """Before the node goes: let reliable subscribers (recorder, run command) receive what is in flight."""
        self._flush_tap()
        if self._refused:  # refused at once: the run's recorder or watcher may not have matched us yet
            deadline = time.monotonic() + REFUSE_LINGER
            while self.pub_events.get_subscription_count() < 2 and time.monotonic() < deadline:
                time.sleep(0.02)
        pubs = [self.pub_sensors, self.pub_state, self.pub_events] + ([self.pub_tap] if self.tap is not None else [])
        for pub in pubs:
            pub.wait_for_all_acked(Duration(seconds=2.0))


def main(argv: list[str] | None = None) -> int:
    return run_node(lambda ctx: PlantNode(ctx), argv)


if __name__ == "__main__":
    raise SystemExit(main())
