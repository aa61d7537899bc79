"""Thin rclpy helpers shared by the nodes: parameter declaration from the schema, QoS, stamps, ``main``.

Parameters are declared from :mod:`ntzcb_sim_node.config` with descriptors (description, read-only for
structural values, the type); they are validated in one place, :func:`ntzcb_sim_node.config.validate`,
and a bad value stops the node with exit code 2 and a message naming the parameter and its bound.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from .config import ConfigError, RunConfig, Value, specs, validate
from .ros_env import apply_ros_env_defaults

# Loop topics: reliable, keep-all so nothing is lost under load (the publisher blocks instead).
LOOP_QOS = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
# Events: reliable and latched so late joiners (recorder, controller) get the whole schedule.
EVENT_QOS = QoSProfile(
    depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

TOPIC_SENSORS = "/sensors/displacement"
TOPIC_COMMAND = "/amb/command"
TOPIC_STATE = "/plant/state"
TOPIC_EVENTS = "/events"
TOPIC_CLOCK = "/clock"
SERVICE_INJECT = "/inject_failure"

_ARRAY_TYPES = {"kinds": Parameter.Type.STRING_ARRAY, "targets": Parameter.Type.STRING_ARRAY}


def declare_config(node: Node, prefixes: Sequence[str]) -> dict[str, Value]:
    """Declare every schema parameter whose name starts with one of ``prefixes``; return the values."""
    out: dict[str, Value] = {}
    for name, spec in specs().items():
        if not name.startswith(tuple(prefixes)):
            continue
        default: Any = spec.default
        typed_empty = isinstance(default, list) and not default
        # dynamic typing lets `-p rotor.speed_rpm:=10000` (an integer) reach our validator, which accepts it.
        desc = ParameterDescriptor(name=name, description=spec.description, read_only=spec.read_only,
                                   dynamic_typing=not typed_empty)
        if typed_empty:
            suffix = name.rsplit("_", 1)[-1]
            default = _ARRAY_TYPES.get(suffix, Parameter.Type.DOUBLE_ARRAY)
        value = node.declare_parameter(name, default, desc).value
        if value is None:
            value = []
        if isinstance(value, tuple) or (hasattr(value, "tolist") and not isinstance(value, (str, bytes))):
            value = list(value)
        out[name] = value
    return out


def load_config(node: Node, prefixes: Sequence[str]) -> RunConfig:
    """Declare and validate; raises :class:`ConfigError` naming the parameter."""
    return validate(declare_config(node, prefixes), source=f"node '{node.get_name()}'")


def sim_stamp(k: int, rate_hz: float) -> Time:
    """Stamp of sample ``k``: exact integer nanoseconds of k / rate_hz."""
    ns = round(k * 1e9 / rate_hz)
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def make_executor(context: Context, kind: str | None = None) -> Any:
    """The executor for our nodes: rclpy's EventsExecutor (fast) unless NTZCB_EXECUTOR=single."""
    kind = kind or os.environ.get("NTZCB_EXECUTOR", "events")
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def run_node(factory: Callable[[Context], Node], argv: Sequence[str] | None = None) -> int:
    """``main`` of a node process: init, spin until done or SIGINT/SIGTERM, clean shutdown.

    Exit codes: 0 normal end or signal, 2 bad configuration, 1 other error. A node signals a normal end
    by completing its ``finished`` future (an ``rclpy.task.Future``) if it has one.
    """
    apply_ros_env_defaults()
    context = Context()
    rclpy.init(args=list(sys.argv if argv is None else argv), context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    stop: list[int] = []

    def on_signal(signum: int, _frame: object) -> None:
        stop.append(signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    node: Node | None = None
    code = 0
    try:
        node = factory(context)
        executor = make_executor(context)
        executor.add_node(node)
        finished = getattr(node, "finished", None) or Future()
        # spin_once in a loop: Python signal handlers run between calls (a blocking spin hides them, and
        # EventsExecutor busy-loops after an rclpy-handled shutdown).
        while not stop and not finished.done() and context.ok():
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0
    except Exception as e:  # an RCLError after SIGTERM invalidated the context is a normal end
        if context.ok():
            raise
        print(f"note: shutdown during spin: {type(e).__name__}", file=sys.stderr)
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return code
