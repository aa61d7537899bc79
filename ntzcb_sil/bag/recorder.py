"""Bag recording: a raw-subscription recorder node writing a rosbag2 bag (MCAP by default) with rosbags.

* Serialized messages go straight to the writer (no deserialize/serialize round trip).
* The bag's log time of every message is its simulation time (``header.stamp``; for ``/clock`` the clock),
  read from the first bytes of the CDR payload, so bags are deterministic and replay in simulation time.
* Message definitions are embedded (MCAP schemas / sqlite3 ``schema`` table), so any rosbag2/MCAP reader
  decodes them without our package.
* The run configuration is in the bag twice: ``custom_data`` of ``metadata.yaml`` (and of the MCAP
  metadata record) and the ``/run/config`` topic (``std_msgs/msg/String``, JSON, log time 0), which is
  the first message written and reaches the disk at once. See docs/bags.md for the keys.
* Bounded loss on SIGKILL: the MCAP chunk is closed and flushed to the OS every ``chunk_bytes`` of records
  and at least every ``flush_period`` wall seconds (sqlite3: a commit). A killed recorder loses at most that
  open chunk; ``ntzcb-sil repair BAG`` rebuilds a complete bag from what reached the file.
* Sequence numbers and counts are accounted (:mod:`ntzcb_sil.bag.record_stats`); gaps are reported.
* The loop topics normally arrive through the plant's record tap (``/plant/tap``, :mod:`ntzcb_sim_node.ros.tap`):
  a batch of a few hundred messages per delivery, written with array operations
  (:mod:`ntzcb_sil.bag.mcap_batch`) instead of one Python call chain per message. ``RecorderNode(tap=False)``
  subscribes to the loop topics themselves (a plant without a tap).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from ament_index_python.packages import get_package_share_directory
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import StoragePlugin
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from msgs_config.msg import CoilCurrentCommand, ContactState, FailureEvent, PlantState, RecordBatch, RotorDisplacement
from ntzcb_sil.bag.cdr_peek import cdr_string, header_seq, stamp_ns
from ntzcb_sil.bag.format import CHUNK_BYTES, CONFIG_TYPE, FLUSH_PERIOD, JSON_KEYS, TOPIC_CONFIG
from ntzcb_sil.bag.mcap_batch import BatchWriter
from ntzcb_sil.bag.mcap_kernel import HEAD as RECORD_HEAD  # bytes of an MCAP message record beyond the payload
from ntzcb_sil.bag.mcap_kernel import record_batch
from ntzcb_sil.bag.mcap_kernel import warm_up as kernels_warm_up
from ntzcb_sil.bag.record_stats import RecordStats
from ntzcb_sim_node.ros.env import apply_ros_env_defaults
from ntzcb_sim_node.ros.intra import IntraBus
from ntzcb_sim_node.ros.roll import EventRoll, peers_before
from ntzcb_sim_node.ros.tap import Batch, decode_batch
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
)
from ntzcb_sim_node.ros.wire import frame_id

READY_SETTLE = 0.3  # [wall s] the recorder's subscriptions stay matched this long before recorder_ready

CUSTOM_TYPES = ("RotorDisplacement", "CoilCurrentCommand", "PlantState", "FailureEvent", "ContactState")
RECORDED = (
    (TOPIC_SENSORS, RotorDisplacement, "msgs_config/msg/RotorDisplacement", LOOP_QOS),
    (TOPIC_COMMAND, CoilCurrentCommand, "msgs_config/msg/CoilCurrentCommand", LOOP_QOS),
    (TOPIC_STATE, PlantState, "msgs_config/msg/PlantState", LOOP_QOS),
    (TOPIC_EVENTS, FailureEvent, "msgs_config/msg/FailureEvent", EVENT_QOS),
    (TOPIC_CLOCK, Clock, "rosgraph_msgs/msg/Clock", LOOP_QOS),
    (TOPIC_CONTACTS, ContactState, "msgs_config/msg/ContactState", LOOP_QOS),
)


def msg_dir() -> Path:
    apply_ros_env_defaults()
    return Path(get_package_share_directory("msgs_config")) / "msg"


def typestore() -> Typestore:
    """rosbags' Kilted typestore plus our message types (parsed from the installed .msg files)."""
    ts = get_typestore(Stores.ROS2_KILTED)
    types: dict[str, Any] = {}
    for name in CUSTOM_TYPES:
        types.update(get_types_from_msg((msg_dir() / f"{name}.msg").read_text(), f"msgs_config/msg/{name}"))
    ts.register(types)
    return ts


class BagRecorder:
    """A rosbags writer with one connection per recorded topic, bounded buffering, and accounting."""

    def __init__(self, path: Path, storage: str = "mcap", chunk_bytes: int = CHUNK_BYTES,
                 flush_period: float = FLUSH_PERIOD, topics: tuple[tuple[str, str], ...] | None = None) -> None:
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}.get(storage)
        if plugin is None:
            raise ValueError(f"storage '{storage}' unknown (mcap | sqlite3)")
        self.path = path
        self.storage = storage
        self.chunk_bytes = chunk_bytes
        self.flush_period = flush_period
        self.ts = typestore()
        kernels_warm_up()  # load the compiled byte kernels now, not inside the first batch of the run
        self.writer = BatchWriter(path, version=9, storage_plugin=plugin)
        self.writer.open()
        wanted = topics if topics is not None else tuple((t, name) for t, _c, name, _q in RECORDED)
        self.conns = {topic: self.writer.add_connection(topic, msgtype, typestore=self.ts)
                      for topic, msgtype in (*wanted, (TOPIC_CONFIG, CONFIG_TYPE))}
        conn = getattr(self.writer.storage, "conn", None)
        if conn is not None:  # sqlite3: commits reach the OS without fsync (survive SIGKILL, not power loss)
            conn.commit()
            conn.execute("PRAGMA synchronous=OFF")
        self.stats = RecordStats()
        self._topic_tables: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}
        self.timeline: list[dict[str, Any]] = []
        self.problems: list[str] = []
        self.config_json = ""
        self.closed = False
        self._pending = 0
        self._last_flush = time.monotonic()

    # ------------------------------------------------------------------ hot path
    def write(self, topic: str, raw: bytes, log_time: int | None = None) -> None:
        """Append one serialized message; its log time is its stamp unless given."""
        if self.closed:
            return
        self.writer.write(self.conns[topic], stamp_ns(raw) if log_time is None else log_time, raw)
        messages = self.stats.messages
        messages[topic] = messages.get(topic, 0) + 1
        self._pending += len(raw) + RECORD_HEAD
        if self._pending >= self.chunk_bytes:
            self.flush()

    def write_batch(self, batch: Batch) -> None:
        """Write the messages of one tap batch, each under its topic, and account for them (one compiled pass:
        :func:`.mcap_kernel.record_batch`)."""
        if self.closed:
            return
        self.stats.tap.add(batch.seq)
        sizes = np.frombuffer(batch.sizes, np.uint32).astype(np.int64)
        if not len(sizes):
            return
        lookup = self._topic_tables.get(batch.topics)
        if lookup is None:
            lookup = self._topic_tables[batch.topics] = (
                np.array([self.conns[t].id if t in self.conns else 0 for t in batch.topics], np.int64),
                np.array([{TOPIC_SENSORS: 0, TOPIC_COMMAND: 1}.get(t, -1) for t in batch.topics], np.int64))
        stats = self.stats
        tracked = (stats.sensors, stats.commands)
        tracks = np.array([(t.first, t.last, t.gaps, t.missing, t.out_of_order) for t in tracked], np.int64)
        records, channels, stamps, offsets, counts, malformed = record_batch(
            np.frombuffer(batch.index, np.uint8), sizes, np.frombuffer(batch.data, np.uint8), *lookup, tracks)
        for track, row in zip(tracked, tracks.tolist(), strict=True):
            track.first, track.last, track.gaps, track.missing, track.out_of_order = row
        stats.malformed += malformed
        messages = stats.messages
        per_channel: dict[int, int] = {}
        for topic, count, cid in zip(batch.topics, counts.tolist(), lookup[0].tolist(), strict=True):
            if count:
                messages[topic] = messages.get(topic, 0) + count
                per_channel[cid] = per_channel.get(cid, 0) + count
        if self.storage == "mcap":
            self.writer.append_records(records, channels, stamps, offsets, per_channel)
        else:
            by_id = {c.id: c for c in self.conns.values()}
            starts = offsets.tolist()
            for cid, ts, at, end in zip(channels.tolist(), stamps.tolist(), starts, [*starts[1:], len(records)],
                                        strict=True):
                self.writer.write(by_id[cid], ts, records[at + RECORD_HEAD:end].tobytes())
        self._pending += len(records)
        if self._pending >= self.chunk_bytes:
            self.flush()

    # ------------------------------------------------------------------ durability
    def flush(self) -> None:
        """Put everything written so far into the file (MCAP: close the chunk; sqlite3: commit)."""
        storage: Any = self.writer.storage
        if self.closed or storage is None:
            return
        pending = getattr(storage, "pending", None)
        if pending is not None:  # BatchMcapWriter: a chunk in memory until closed
            if pending():
                storage.close_chunk()
            storage.bio.flush()
        conn = getattr(storage, "conn", None)
        if conn is not None:  # rosbags Sqlite3Writer: one transaction until close
            conn.commit()
        self._pending = 0
        self._last_flush = time.monotonic()
        self.stats.flushes += 1

    def flush_if_due(self) -> None:
        """Flush if something is pending and the last flush is ``flush_period`` old (a timer calls this)."""
        if self._pending and time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    # ------------------------------------------------------------------ metadata
    def set_metadata(self, key: str, value: str) -> None:
        self.writer.set_custom_data(key, value)

    def set_run_config(self, meta: dict[str, str]) -> None:
        """Record the run configuration: custom_data keys and the ``/run/config`` message (flushed now)."""
        for k, v in meta.items():
            self.writer.set_custom_data(k, v)
        doc = {k: (json.loads(v) if k in JSON_KEYS else v) for k, v in meta.items()}
        self.config_json = json.dumps(doc, sort_keys=True)
        self.write(TOPIC_CONFIG, cdr_string(self.config_json), log_time=0)
        self.flush()

    def note_event(self, raw: bytes) -> FailureEvent:
        """Decode an event (rare) into the failure timeline kept in the bag's metadata."""
        msg = deserialize_message(raw, FailureEvent)
        self.timeline.append({"id": msg.id, "kind": msg.kind, "target": msg.target, "t_apply": msg.t_apply,
                              "duration": msg.duration, "value": msg.value, "source": msg.source,
                              "stamp": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9,
                              **({} if msg.kind == "run_complete" else {"detail": msg.detail})})
        return msg

    def close(self, summary: dict[str, Any] | None = None, params: dict[str, Any] | None = None,
              interrupted: bool = False) -> list[str]:
        """Account for the run, store the accounting and timeline in custom_data, close. Returns problems.

        ``summary`` is the plant's ``run_complete`` summary or, for a plant stopped before its end, what it
        published (``{"steps": n}`` from its ``plant_stopped``); None: unknown (only gaps are checked)."""
        if self.closed:
            return self.problems
        self.problems = self.stats.accounting(summary, params or {})
        self.writer.set_custom_data("record_stats", self.stats.to_json())
        self.writer.set_custom_data("record_complete", "false" if self.problems else "true")
        if interrupted:
            self.writer.set_custom_data("interrupted", "true")
        self.writer.set_custom_data("timeline", json.dumps(self.timeline, sort_keys=True))
        self.closed = True
        self.writer.close()
        return self.problems


class RecorderNode(Node):
    """Hands the bytes of every recorded message to a :class:`BagRecorder`: the loop topics from the plant's
    record tap (``tap=True``; ``/plant/tap`` or the intra-process bus) or their own raw subscriptions,
    ``/events`` always from its own subscription."""

    def __init__(self, recorder: BagRecorder, context: Context | None = None, name: str = "recorder",
                 bus: IntraBus | None = None, tap: bool = False, peers: tuple[str, ...] = (),
                 run_id: str = "") -> None:
        super().__init__(name, context=context)
        self.recorder = recorder
        self.run_complete: str | None = None
        # The run's identity (sim.run_id): tap batches and events of another run are not written, only counted
        # (ntzcb_sim_node/ros/foreign.py); the plant reports them too.
        self.run_id = run_id
        self.foreign = 0
        self.plant_stopped: int | None = None  # samples a plant stopped early says it published (plant_stopped)
        # /events counted by publisher into the bag's accounting; recorder_ready waits for the markers of the
        # peers before the recorder in the start chain (``peers``: those the run has; ros/roll.py).
        self.roll = EventRoll(recorder.stats.events)
        self._peers = peers_before("recorder", peers)
        # The loop topics come from the plant's record tap (tap=True: sim.record_tap) or their own topics;
        # composed in-process, from the intra-process bus (ntzcb_sim_node.ros.intra).
        sources = [(topic, msg_type, qos) for topic, msg_type, _name, qos in RECORDED
                   if not (tap and topic in TAP_TOPICS)] + ([(TOPIC_TAP, RecordBatch, TAP_QOS)] if tap else [])
        self.on_bus = set() if bus is None else ({TOPIC_TAP} if tap else set(TAP_TOPICS))
        for topic in self.on_bus:
            assert bus is not None
            bus.subscribe(topic, self._callback(topic))
        wanted = [source for source in sources if source[0] not in self.on_bus]
        self.subs = {topic: self.create_subscription(msg_type, topic, self._callback(topic), qos, raw=True)
                     for topic, msg_type, qos in wanted}
        self.ready = False
        self._events_pub = self.create_publisher(FailureEvent, TOPIC_EVENTS, EVENT_QOS)
        self._matched_since: float | None = None
        self._ready_timer = self.create_timer(0.01, self._check_ready)
        self._flush_timer = self.create_timer(recorder.flush_period, recorder.flush_if_due)
        self._config_pub = self.create_publisher(String, TOPIC_CONFIG, EVENT_QOS)
        if recorder.config_json:
            self._config_pub.publish(String(data=recorder.config_json))

    def _check_ready(self) -> None:
        """Once every recorded topic has its publishers matched, tell the plant (``recorder_ready``).

        The counts are this side's matches (our readers found the writers); the writers find our readers
        through their own discovery, usually within milliseconds but later on a loaded machine (a
        controller that had not yet matched us lost its first commands). So the condition must hold for
        ``READY_SETTLE`` seconds first; the end-of-run accounting still catches anything lost."""
        need = {TOPIC_SENSORS: 1, TOPIC_COMMAND: 1, TOPIC_STATE: 1, TOPIC_CLOCK: 1, TOPIC_CONTACTS: 1, TOPIC_TAP: 1,
                TOPIC_EVENTS: 2 + len(self._peers)}  # our own writer, the plant's and the peers'
        if (not all(self.subs[t].get_publisher_count() >= n for t, n in need.items() if t in self.subs)
                or self.roll.lacking(self._peers)):
            self._matched_since = None
            return
        now = time.monotonic()
        if self._matched_since is None:
            self._matched_since = now
        if now - self._matched_since >= READY_SETTLE:
            self._ready_timer.cancel()
            self.ready = True
            msg = FailureEvent(kind="recorder_ready", source="recorder", detail="all recorded topics matched")
            msg.header.frame_id = self.run_id
            self._events_pub.publish(msg)

    def drained(self, summary: dict[str, Any]) -> bool:
        """Whether the bag holds everything the plant's end-of-run ``summary`` says it published/received
        (loop messages and, by publisher, events)."""
        got = self.recorder.stats.messages
        events = summary.get("events")
        return (self.run_complete is not None
                and got.get(TOPIC_SENSORS, 0) >= int(summary.get("steps", 0))
                and got.get(TOPIC_COMMAND, 0) >= int(summary.get("commands", 0))
                and not (isinstance(events, dict) and self.roll.shortfall(events)))

    def drained_upto(self, samples: int) -> bool:
        """Whether the bag holds the first ``samples`` sensor samples (those a stopped plant published)."""
        return self.recorder.stats.messages.get(TOPIC_SENSORS, 0) >= samples

    def _callback(self, topic: str) -> Any:
        rec = self.recorder
        if topic == TOPIC_TAP:
            def on_tap(raw: bytes) -> None:
                try:
                    batch = decode_batch(raw)
                except ValueError:  # counted; the accounting then reports the samples it held as lost
                    rec.stats.malformed += 1
                    return
                if batch.run_id != self.run_id:  # another run's plant
                    self.foreign += 1
                    return
                rec.write_batch(batch)
            return on_tap
        sequenced = {TOPIC_SENSORS: rec.stats.sensors.add, TOPIC_COMMAND: rec.stats.commands.add}
        if topic in sequenced:  # sample-indexed topics: account for every seq
            check, write = sequenced[topic], rec.write

            def on_sequenced(raw: bytes) -> None:
                check(header_seq(raw))
                write(topic, raw)
            return on_sequenced
        if topic == TOPIC_EVENTS:
            def on_event(raw: bytes) -> None:
                if len(raw) < 16 or frame_id(raw) != self.run_id:  # another run's event
                    self.foreign += 1
                    return
                rec.write(topic, raw)
                msg = rec.note_event(raw)
                self.roll.note(msg.kind, msg.source, msg.value)
                if msg.kind == "run_complete":
                    self.run_complete = msg.detail
                    rec.set_metadata("run_summary", msg.detail)  # the plant's summary (realtime: lateness_us, ...)
                elif msg.kind == "plant_stopped" and msg.source == "plant":
                    self.plant_stopped = int(msg.value)
            return on_event

        def on_raw(raw: bytes) -> None:
            rec.write(topic, raw)
        return on_raw
