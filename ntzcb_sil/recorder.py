"""Bag recording: a raw-subscription recorder node writing a rosbag2 bag (MCAP by default) with rosbags.

* Serialized messages go straight to the writer (no deserialize/serialize round trip).
* The bag's log time of every message is its simulation time (``header.stamp``; for ``/clock`` the clock),
  read from the first bytes of the CDR payload, so bags are deterministic and replay in simulation time.
* Message definitions are embedded (MCAP schemas), so any rosbag2/MCAP reader decodes them without our
  package. The run configuration goes into the bag metadata (``custom_data``).
* ``/sensors/displacement`` sequence numbers are checked: any gap is counted and reported.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_share_directory
from rclpy.context import Context
from rclpy.node import Node
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from rosgraph_msgs.msg import Clock

from msgs_config.msg import CoilCurrentCommand, FailureEvent, PlantState, RotorDisplacement
from ntzcb_sim_node.ros_util import (
    EVENT_QOS,
    LOOP_QOS,
    TOPIC_CLOCK,
    TOPIC_COMMAND,
    TOPIC_EVENTS,
    TOPIC_SENSORS,
    TOPIC_STATE,
)

CUSTOM_TYPES = ("RotorDisplacement", "CoilCurrentCommand", "PlantState", "FailureEvent")
RECORDED = (
    (TOPIC_SENSORS, RotorDisplacement, "msgs_config/msg/RotorDisplacement", LOOP_QOS),
    (TOPIC_COMMAND, CoilCurrentCommand, "msgs_config/msg/CoilCurrentCommand", LOOP_QOS),
    (TOPIC_STATE, PlantState, "msgs_config/msg/PlantState", LOOP_QOS),
    (TOPIC_EVENTS, FailureEvent, "msgs_config/msg/FailureEvent", EVENT_QOS),
    (TOPIC_CLOCK, Clock, "rosgraph_msgs/msg/Clock", LOOP_QOS),
)


def msg_dir() -> Path:
    return Path(get_package_share_directory("msgs_config")) / "msg"


def typestore() -> Typestore:
    """rosbags' Kilted typestore plus our message types (parsed from the installed .msg files)."""
    ts = get_typestore(Stores.ROS2_KILTED)
    types: dict[str, Any] = {}
    for name in CUSTOM_TYPES:
        types.update(get_types_from_msg((msg_dir() / f"{name}.msg").read_text(), f"msgs_config/msg/{name}"))
    ts.register(types)
    return ts


def stamp_ns(raw: bytes) -> int:
    """Nanoseconds of the leading builtin_interfaces/Time (header.stamp or Clock.clock) of a CDR message."""
    sec, nsec = struct.unpack_from("<iI", raw, 4)
    return sec * 1_000_000_000 + nsec


def sensor_seq(raw: bytes) -> int:
    """``seq`` of a serialized RotorDisplacement (after header.stamp and header.frame_id)."""
    (slen,) = struct.unpack_from("<I", raw, 12)
    rel = 12 + slen  # offset in the payload after the 4-byte encapsulation header
    align = 8 if raw[1] in (0, 1) else 4  # XCDR1 aligns 8-byte primitives to 8, XCDR2 to 4
    rel = (rel + align - 1) // align * align
    (seq,) = struct.unpack_from("<Q", raw, 4 + rel)
    return int(seq)


@dataclass
class RecordStats:
    messages: dict[str, int] = field(default_factory=dict)
    sensor_first: int = -1
    sensor_last: int = -1
    gaps: int = 0
    missing: int = 0
    out_of_order: int = 0

    def check_sensor(self, seq: int) -> None:
        if self.sensor_first < 0:
            self.sensor_first = seq
        elif seq <= self.sensor_last:
            self.out_of_order += 1
            return
        elif seq != self.sensor_last + 1:
            self.gaps += 1
            self.missing += seq - self.sensor_last - 1
        self.sensor_last = seq


class BagRecorder:
    """A rosbags writer with one connection per recorded topic."""

    def __init__(self, path: Path, storage: str = "mcap") -> None:
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}.get(storage)
        if plugin is None:
            raise ValueError(f"storage '{storage}' unknown (mcap | sqlite3)")
        self.path = path
        self.ts = typestore()
        self.writer = Writer(path, version=9, storage_plugin=plugin)
        self.writer.open()
        self.conns = {topic: self.writer.add_connection(topic, msgtype, typestore=self.ts)
                      for topic, _t, msgtype, _q in RECORDED}
        self.stats = RecordStats()
        self.closed = False

    def write(self, topic: str, raw: bytes) -> None:
        if self.closed:
            return
        self.writer.write(self.conns[topic], stamp_ns(raw), raw)
        self.stats.messages[topic] = self.stats.messages.get(topic, 0) + 1

    def set_metadata(self, key: str, value: str) -> None:
        self.writer.set_custom_data(key, value)

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.writer.close()


class RecorderNode(Node):
    """Subscribes raw to every recorded topic and hands the bytes to a :class:`BagRecorder`."""

    def __init__(self, recorder: BagRecorder, context: Context | None = None, name: str = "recorder") -> None:
        super().__init__(name, context=context)
        self.recorder = recorder
        self.run_complete: str | None = None
        self.subs = {topic: self.create_subscription(msg_type, topic, self._callback(topic), qos, raw=True)
                     for topic, msg_type, _name, qos in RECORDED}
        self.ready = False
        self._events_pub = self.create_publisher(FailureEvent, TOPIC_EVENTS, EVENT_QOS)
        self._ready_timer = self.create_timer(0.01, self._check_ready)

    def _check_ready(self) -> None:
        """Once every recorded topic has its publishers matched, tell the plant (``recorder_ready``)."""
        need = {TOPIC_SENSORS: 1, TOPIC_COMMAND: 1, TOPIC_STATE: 1, TOPIC_CLOCK: 1, TOPIC_EVENTS: 2}
        if all(self.subs[t].get_publisher_count() >= n for t, n in need.items()):
            self._ready_timer.cancel()
            self.ready = True
            msg = FailureEvent(kind="recorder_ready", source="recorder", detail="all recorded topics matched")
            self._events_pub.publish(msg)

    def _callback(self, topic: str) -> Any:
        rec = self.recorder
        if topic == TOPIC_SENSORS:
            def on_sensor(raw: bytes) -> None:
                rec.stats.check_sensor(sensor_seq(raw))
                rec.write(topic, raw)
            return on_sensor
        if topic == TOPIC_EVENTS:
            def on_event(raw: bytes) -> None:
                rec.write(topic, raw)
                if b"run_complete" in raw:
                    from rclpy.serialization import deserialize_message

                    msg = deserialize_message(raw, FailureEvent)
                    if msg.kind == "run_complete":
                        self.run_complete = msg.detail
            return on_event

        def on_raw(raw: bytes) -> None:
            rec.write(topic, raw)
        return on_raw
