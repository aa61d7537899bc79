"""The intra-process bus's drain (ntzcb_sim_node/ros/intra.py): one batch per executor callback, or, with a
budget (in-process realtime runs), on past the batch until the budget is spent; order kept either way."""

from __future__ import annotations

from typing import Any

from ntzcb_sim_node.ros.intra import MIRROR_PERIOD, DdsMirror, IntraBus


class _Timer:
    """Stands in for the zero-period rclpy timer that schedules the drain."""

    def __init__(self) -> None:
        self.armed = False

    def cancel(self) -> None:
        self.armed = False

    def reset(self) -> None:
        self.armed = True


def _chain(bus: IntraBus, n: int) -> list[int]:
    """A ping-pong like the loop's: each message on 'a' answers on 'b' and back, ``n`` messages in all."""
    got: list[int] = []

    def on(topic: str) -> None:
        def cb(raw: bytes) -> None:
            i = int(raw)
            got.append(i)
            if i + 1 < n:
                bus.publish("b" if topic == "a" else "a", str(i + 1).encode())
        bus.subscribe(topic, cb)
    on("a")
    on("b")
    bus._timer = _Timer()
    bus.publish("a", b"0")
    return got


def test_without_a_budget_a_drain_delivers_one_batch() -> None:
    bus = IntraBus(batch=16)
    got = _chain(bus, 100)
    bus._drain()
    assert got == list(range(16)) and bus._timer.armed  # more pending: the timer stays armed
    while bus._timer.armed:
        bus._drain()
    assert got == list(range(100)) and bus.delivered == 100


def test_with_a_budget_a_drain_goes_on_past_the_batch() -> None:
    bus = IntraBus(batch=16, budget=60.0)  # far more than the chain needs
    got = _chain(bus, 1000)
    bus._drain()
    assert got == list(range(1000)) and not bus._timer.armed and bus.delivered == 1000


def test_a_spent_budget_ends_the_drain_after_the_batch() -> None:
    bus = IntraBus(batch=16, budget=0.0)
    got = _chain(bus, 100)
    bus._drain()
    assert got == list(range(16)) and bus._timer.armed


class _Node:
    """Stands in for an rclpy node: records the timers created on it."""

    def __init__(self) -> None:
        self.timers: list[tuple[float, Any]] = []

    def create_timer(self, period: float, callback: Any) -> None:
        self.timers.append((period, callback))


class _Publisher:
    def __init__(self, subscribers: int) -> None:
        self.subscribers = subscribers
        self.sent: list[bytes] = []

    def get_subscription_count(self) -> int:
        return self.subscribers

    def publish(self, raw: bytes) -> None:
        self.sent.append(raw)


def test_the_mirrors_of_a_node_share_one_timer_and_publish_only_to_outside_subscribers() -> None:
    """rclpy's EventsExecutor warns from 8 timers on a node's clock (the plant had 4 mirrors of its own): all
    the mirrors of a node are refreshed by one timer; a mirror publishes only while a subscriber outside the
    process (more than the local ones) exists."""
    node, other = _Node(), _Node()
    pubs = [_Publisher(0), _Publisher(1), _Publisher(2)]
    mirrors = [DdsMirror(node, pubs[0]), DdsMirror(node, pubs[1]), DdsMirror(node, pubs[2], local_subscribers=2)]
    DdsMirror(other, _Publisher(1))
    assert len(node.timers) == 1 and len(other.timers) == 1 and node.timers[0][0] == MIRROR_PERIOD
    for m in mirrors:
        m.publish(b"x")
    assert [p.sent for p in pubs] == [[], [], []]  # not yet refreshed: nothing goes to DDS
    node.timers[0][1]()
    assert [m.live for m in mirrors] == [False, True, False]
    for m in mirrors:
        m.publish(b"y")
    assert [p.sent for p in pubs] == [[], [b"y"], []]
    pubs[0].subscribers = 1  # an outside subscriber appears (ros2 topic echo)
    node.timers[0][1]()
    mirrors[0].publish(b"z")
    assert pubs[0].sent == [b"z"]
