"""Read our bags back with rosbags (using only the message definitions embedded in the bag)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader


@dataclass
class SensorSeries:
    seq: np.ndarray  # (n,) sample index
    t: np.ndarray  # (n,) simulation time [s]
    y: np.ndarray  # (n, 4) [xb, yb, xs, ys] [m]


@dataclass
class BagContents:
    sensors: SensorSeries
    commands: dict[str, np.ndarray]  # seq, t, u (n,4), left_active
    events: list[dict[str, Any]]
    states: list[Any]
    counts: dict[str, int]
    metadata: dict[str, str]


def read_bag(path: Path | str, with_states: bool = True) -> BagContents:
    path = Path(path)
    seq: list[int] = []
    ts: list[float] = []
    ys: list[tuple[float, float, float, float]] = []
    cseq: list[int] = []
    ct: list[float] = []
    cu: list[tuple[float, float, float, float]] = []
    cleft: list[bool] = []
    events: list[dict[str, Any]] = []
    states: list[Any] = []
    counts: dict[str, int] = {}
    with AnyReader([path]) as reader:
        for conn, _t, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/plant/state" and not with_states:
                continue
            if conn.topic == "/clock":
                continue
            msg: Any = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/sensors/displacement":
                seq.append(msg.seq)
                ts.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                ys.append((msg.xb, msg.yb, msg.xs, msg.ys))
            elif conn.topic == "/amb/command":
                cseq.append(msg.seq)
                ct.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                cu.append((msg.i_xb, msg.i_yb, msg.i_xa, msg.i_ya))
                cleft.append(bool(msg.left_active))
            elif conn.topic == "/events":
                events.append({"id": msg.id, "kind": msg.kind, "target": msg.target, "t_apply": msg.t_apply,
                               "duration": msg.duration, "value": msg.value, "source": msg.source,
                               "detail": msg.detail,
                               "stamp": msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9})
            elif conn.topic == "/plant/state":
                states.append(msg)
        metadata = _custom_data(reader)
    order = np.argsort(np.array(seq, dtype=np.int64), kind="stable")
    corder = np.argsort(np.array(cseq, dtype=np.int64), kind="stable")
    sensors = SensorSeries(np.array(seq, dtype=np.int64)[order], np.array(ts)[order],
                           np.array(ys, dtype=float).reshape(-1, 4)[order])
    commands = {"seq": np.array(cseq, dtype=np.int64)[corder], "t": np.array(ct)[corder],
                "u": np.array(cu, dtype=float).reshape(-1, 4)[corder], "left_active": np.array(cleft)[corder]}
    return BagContents(sensors, commands, events, states, counts, metadata)


def _custom_data(reader: AnyReader) -> dict[str, str]:
    out: dict[str, str] = {}
    for r in getattr(reader, "readers", []):
        meta = getattr(r, "metadata", None)
        if isinstance(meta, dict):
            out.update(meta.get("custom_data") or {})
    return out
