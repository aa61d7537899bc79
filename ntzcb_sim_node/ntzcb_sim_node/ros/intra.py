"""Intra-process composition for rclpy: serialized loop messages handed between composed nodes directly.

rclpy has no intra-process transport (rclcpp's), so nodes composed in one process would still pay a full
DDS round trip per message. With ``--in-process`` the plant, the controller and the recorder share an
:class:`IntraBus` instead: a publish appends the CDR bytes to a queue and a zero-period timer delivers them
to the local subscribers, at most ``batch`` messages per executor callback so that services, events and
timers keep being served in between. The bytes are the same as on the wire (``wire.py``), so the run is
bit-identical to the DDS path. Nodes still publish on their DDS topics while anything outside the process
subscribes (``ros2 topic echo``, another recorder): :meth:`IntraBus.external` tells them, refreshed twice a
second.

Each return to the executor between two drains costs ~70-170 µs here (EventsExecutor ``spin_once`` and the run
loop): in a ``realtime`` run at 20 kHz that is a hole of one to three periods every ~120 periods (256
messages), ~2 % of the periods released late. A bus with a ``budget`` [wall s] goes on draining past
``batch`` messages until the budget is spent (checked every ``batch`` messages), so the executor is
served every ``budget`` seconds instead (``ntzcb-sil run`` uses 0.25 s in realtime mode: 4.1 % of the
periods late against 7.5 % with 0.1 s, medians of 6 alternated runs; 0.1 s had given 3.5 % against 6.6 %
with 20 ms and 6.7 % with one batch, medians of 3; the timers due in between, the watchdog's 50 ms, the
graph checks' 0.25 s, a service call, run late by up to that much).
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import Any

from rclpy.node import Node


class IntraBus:
    def __init__(self, batch: int = 256, budget: float | None = None) -> None:
        self.batch = batch
        self.budget = budget  # [wall s] drain on past ``batch`` messages for this long (None: one batch)
        self._subs: dict[str, list[Callable[[bytes], None]]] = {}
        self._queue: deque[tuple[str, bytes]] = deque()
        self._timer: Any = None
        self._idle = True
        self.delivered = 0

    def attach(self, node: Node) -> None:
        """Deliver from ``node``'s executor (call once, with the node that drives the loop)."""
        self._timer = node.create_timer(0.0, self._drain)
        self._timer.cancel()

    def subscribers(self, topic: str) -> int:
        return len(self._subs.get(topic, ()))

    def subscribe(self, topic: str, callback: Callable[[bytes], None]) -> None:
        self._subs.setdefault(topic, []).append(callback)

    def publish(self, topic: str, raw: bytes) -> None:
        self._queue.append((topic, raw))
        if self._idle and self._timer is not None:
            self._idle = False
            self._timer.reset()

    def _drain(self) -> None:
        q, subs = self._queue, self._subs
        end = None if self.budget is None else time.perf_counter() + self.budget
        while True:
            for _ in range(self.batch):
                if not q:
                    self._idle = True
                    self._timer.cancel()
                    return
                topic, raw = q.popleft()
                for cb in subs.get(topic, ()):
                    cb(raw)
                self.delivered += 1
            if end is None or time.perf_counter() >= end:
                return


MIRROR_PERIOD = 0.5  # [s] how often the mirrors of a node look for subscribers outside the process


class DdsMirror:
    """Publishes to DDS only while subscribers outside the process exist (checked every ``MIRROR_PERIOD``).

    The mirrors of one node share one timer: rclpy's EventsExecutor warns ("the number of timers associated
    with this clock is large") from 8 timers on a node's clock, which the plant's four mirrors used to pass,
    and each timer callback is one more turn of the executor in a realtime run."""

    def __init__(self, node: Node, publisher: Any, local_subscribers: int = 0) -> None:
        self.publisher = publisher
        self.local = local_subscribers
        self.live = False
        group: list[DdsMirror] | None = getattr(node, "_ntzcb_dds_mirrors", None)
        if group is None:
            group = []
            node._ntzcb_dds_mirrors = group  # type: ignore[attr-defined]
            members = group

            def refresh() -> None:
                for m in members:
                    m._refresh()
            node.create_timer(MIRROR_PERIOD, refresh)
        group.append(self)

    def _refresh(self) -> None:
        self.live = self.publisher.get_subscription_count() > self.local

    def publish(self, raw: bytes) -> None:
        if self.live:
            self.publisher.publish(raw)
