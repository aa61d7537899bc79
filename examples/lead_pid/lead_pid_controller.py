"""Example controller: PID + lead at 5 kHz, written only against the controller contract.

    ntzcb-sil run levitated --controller ".venv/bin/python examples/lead_pid/lead_pid_controller.py" \
        --set controller.rate_hz=5000

It imports rclpy, our message types (msgs_config), numpy and the standard library, nothing of the project
(docs/controller-contract.md is all it relies on; tests/test_lead_pid.py checks its imports). The law is
:mod:`lead_pid_law` beside it, with the parameters of ``law.json`` (written by ``design.py``; ``--law PATH``
for another file). Per sample of ``/sensors/displacement`` of its run (``NTZCB_RUN_ID`` in ``frame_id``) it
publishes one ``/amb/command`` with the sample's ``seq`` and stamp (lockstep); a channel flagged invalid
(sensor dropout) is held at its last valid reading. It announces ``controller_ready`` on ``/events`` once
its command publisher is matched and the injector's ``armed`` is here. It learns the left-AMB failures
(``left_amb_failure``; ``amb_power_loss`` of ``left``/``both``) from the schedule and the service (``source``
schedule or service) and from the plant (its acknowledgement, its watchdog), each with ``t_apply``: from sample
``ceil(t_apply rate)`` on: from then on
``left_active`` is false, ``i_xb = i_yb = 0`` and the right end is controlled alone. It refuses (exit 2, one
line) a rate ``NTZCB_RATE_HZ`` other than the one its law was designed for, and exits 0 on SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
from pathlib import Path

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from msgs_config.msg import CoilCurrentCommand, FailureEvent, RotorDisplacement

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lead_pid_law import LawParams, LeadPidLaw

LOOP_QOS = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
EVENT_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
LAW_FILE = Path(__file__).resolve().parent / "law.json"
LEFT_FAILURES = {("left_amb_failure", "left"), ("left_amb_failure", ""), ("amb_power_loss", "left"),
                 ("amb_power_loss", "both")}


class LeadPidController(Node):
    def __init__(self, law: LawParams, run_id: str, rate_hz: float, left_active: bool) -> None:
        super().__init__("lead_pid_controller")
        self.law = LeadPidLaw(law)
        self.run_id, self.rate_hz = run_id, rate_hz
        self.left_active = left_active
        self.left_off_at: int | None = None if left_active else 0  # first sample without the left AMB
        self.held = [0.0, 0.0, 0.0, 0.0]  # last valid reading per channel [m]
        self.armed = self.ready = False
        self.cmd = self.create_publisher(CoilCurrentCommand, "/amb/command", LOOP_QOS)
        self.events = self.create_publisher(FailureEvent, "/events", EVENT_QOS)
        self.create_subscription(RotorDisplacement, "/sensors/displacement", self.on_sample, LOOP_QOS)
        self.create_subscription(FailureEvent, "/events", self.on_event, EVENT_QOS)
        self.timer = self.create_timer(0.01, self.announce)

    def on_event(self, e: FailureEvent) -> None:
        if e.header.frame_id != self.run_id:
            return  # another run's
        if e.kind == "armed" and e.source == "injector":
            self.armed = True
        if (e.kind, e.target) in LEFT_FAILURES:
            k = max(0, math.ceil(e.t_apply * self.rate_hz - 1e-9))
            self.left_off_at = k if self.left_off_at is None else min(self.left_off_at, k)

    def announce(self) -> None:
        if self.ready or not self.armed or self.cmd.get_subscription_count() < 1:
            return
        self.ready = True
        self.timer.cancel()
        msg = FailureEvent(kind="controller_ready", source="controller", value=0.0,
                           detail="lead_pid example (examples/lead_pid)")
        msg.header.frame_id = self.run_id
        self.events.publish(msg)

    def on_sample(self, s: RotorDisplacement) -> None:
        if s.header.frame_id != self.run_id:
            return
        held = self.held
        for i, v in enumerate((s.xb, s.yb, s.xs, s.ys)):
            if s.valid[i] and math.isfinite(v):
                held[i] = v
        if self.left_active and self.left_off_at is not None and s.seq >= self.left_off_at:
            self.left_active = False
            self.law.axes[0].reset()
            self.law.axes[1].reset()
        axes = self.law.axes
        c = CoilCurrentCommand()
        c.header = s.header  # the sample's stamp and the run's frame_id
        c.seq = s.seq
        if self.left_active:
            c.i_xb, c.i_yb = axes[0].update(held[0]), axes[1].update(held[1])
        else:
            c.i_xb = c.i_yb = 0.0
        c.i_xa, c.i_ya = axes[2].update(held[2]), axes[3].update(held[3])
        c.left_active, c.right_active = self.left_active, True
        self.cmd.publish(c)


def main(argv: list[str] | None = None) -> int:
    args = rclpy.utilities.remove_ros_args(sys.argv if argv is None else argv)
    ap = argparse.ArgumentParser(prog="lead_pid_controller", description=__doc__.split("\n\n")[0])
    ap.add_argument("--law", type=Path, default=LAW_FILE, help=f"the law's parameters (default {LAW_FILE})")
    opts = ap.parse_args(args[1:])
    try:
        law = LawParams.from_dict(json.loads(opts.law.read_text()))
    except (OSError, ValueError, TypeError) as e:
        print(f"lead_pid_controller: error: --law {opts.law}: {e}", file=sys.stderr)
        return 2
    rate = float(os.environ.get("NTZCB_RATE_HZ", law.rate_hz))
    if rate != law.rate_hz:
        print(f"lead_pid_controller: error: NTZCB_RATE_HZ = {rate:g}: must be {law.rate_hz:g} Hz, the rate the "
              f"law of {opts.law} was designed for (--set controller.rate_hz={law.rate_hz:g})", file=sys.stderr)
        return 2
    left = os.environ.get("NTZCB_INITIAL_SUPPORT", "levitated") == "levitated"
    # SIGTERM/SIGINT end the loop between two callbacks (rclpy's own handlers would shut the context down under
    # a callback that is publishing: "publisher's context is invalid", exit code 1)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=sys.argv if argv is None else argv, signal_handler_options=SignalHandlerOptions.NO)
    node = LeadPidController(law, os.environ.get("NTZCB_RUN_ID", ""), rate, left)
    # rclpy's EventsExecutor: a sample's round trip costs about half of what the default executor's does (one
    # wait set rebuilt per callback); spun in slices so that the signal flag is looked at.
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
