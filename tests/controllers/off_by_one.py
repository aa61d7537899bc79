#!/usr/bin/env python3
"""A controller written against docs/controller-contract.md only (its rclpy skeleton), with a deliberate fault.

``--fault``: ``off_by_one`` answers sample k with seq k + 1 (the default); ``never_ready`` never announces
``controller_ready``; ``nan`` answers every sample with NaN currents; ``foreign_frame`` answers with another
``header.frame_id`` than ``NTZCB_RUN_ID``; ``none`` keeps the contract (its law commands zero control
currents: it joins and answers in lockstep, it does not hold the rotor). Used by tests/test_conformance.py.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from msgs_config.msg import CoilCurrentCommand, FailureEvent, RotorDisplacement

LOOP_QOS = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
EVENT_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Controller(Node):
    def __init__(self, fault: str) -> None:
        super().__init__("my_controller")
        self.fault = fault
        self.run_id = os.environ.get("NTZCB_RUN_ID", "")
        self.left_active = os.environ.get("NTZCB_INITIAL_SUPPORT", "levitated") == "levitated"
        self.armed = False
        self.ready = False
        self.cmd = self.create_publisher(CoilCurrentCommand, "/amb/command", LOOP_QOS)
        self.events = self.create_publisher(FailureEvent, "/events", EVENT_QOS)
        self.create_subscription(RotorDisplacement, "/sensors/displacement", self.on_sample, LOOP_QOS)
        self.create_subscription(FailureEvent, "/events", self.on_event, EVENT_QOS)
        self.create_timer(0.01, self.announce)

    def on_event(self, e: FailureEvent) -> None:
        if e.header.frame_id != self.run_id:
            return
        if e.kind == "armed" and e.source == "injector":
            self.armed = True
        if e.kind == "left_amb_failure" and e.source == "plant":  # applied: the left AMB is gone
            self.left_active = False

    def announce(self) -> None:
        if self.ready or not self.armed or self.cmd.get_subscription_count() < 1 or self.fault == "never_ready":
            return
        self.ready = True
        msg = FailureEvent(kind="controller_ready", source="controller", value=0.0)
        msg.header.frame_id = self.run_id
        self.events.publish(msg)

    def on_sample(self, s: RotorDisplacement) -> None:
        if s.header.frame_id != self.run_id:
            return
        c = CoilCurrentCommand()
        c.header = s.header  # the sample's stamp and the run's frame_id
        c.seq = s.seq + 1 if self.fault == "off_by_one" else s.seq
        c.i_xb = c.i_yb = c.i_xa = c.i_ya = 0.0  # the law goes here (left currents 0 once left_active is false)
        if self.fault == "nan":
            c.i_xb = c.i_yb = c.i_xa = c.i_ya = float("nan")
        if self.fault == "foreign_frame":
            c.header.frame_id = "someone-else"
        c.left_active, c.right_active = self.left_active, True
        self.cmd.publish(c)


def main() -> int:
    own = sys.argv[1:sys.argv.index("--ros-args")] if "--ros-args" in sys.argv else sys.argv[1:]
    fault = own[own.index("--fault") + 1] if "--fault" in own else "off_by_one"
    # SIGTERM/SIGINT end the loop between two callbacks (rclpy's own handlers would shut the context down
    # under a callback that is publishing: "publisher's context is invalid", exit code 1)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
    node = Controller(fault)
    executor = SingleThreadedExecutor()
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
