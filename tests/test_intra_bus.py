"""The intra-process bus's drain (ntzcb_sim_node/ros/intra.py): one batch per executor callback, or, with a
budget (in-process realtime runs), on past the batch until the budget is spent; order kept either way."""

from __future__ import annotations

from ntzcb_sim_node.ros.intra import IntraBus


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
