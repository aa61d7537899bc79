"""Foreign participants: another graph's nodes in a run's ROS domain are refused or ignored, and reported.

A run normally has a ROS domain of its own (``ntzcb_sil.run.domains``), but a user may share one (their
``ROS_DOMAIN_ID``, nodes started by hand), so the nodes do not trust the domain alone. Two checks:

* **Run identity.** Every node of a run gets the same ``sim.run_id`` (``ntzcb-sil run`` draws 12 random hex
  digits per run; ``""`` for nodes started by hand). It is the ``header.frame_id`` of every loop message
  (``/sensors/displacement``, ``/amb/command``, ``/plant/state``), of the record tap's batches and of every
  ``/events`` message. A node takes only messages of its own identity (:class:`~.wire.LoopWire`,
  :func:`ours`); anything else is another graph's: ignored (never integrated, never answered, never
  recorded), counted and reported (``foreign_message`` events, rate-limited). Another run's nodes cannot
  have the identity: it is random per run and given only to the run's own nodes. (It is not a secret: a
  node that copies it from the traffic is an attack, not a mix-up; see "Network and safety" in the README.)
* **Publishers in the graph.** :class:`GraphWatch` counts the publishers of the topics a node owns or
  consumes, and the servers of the services it serves, every :data:`GRAPH_PERIOD` seconds: the plant
  expects one publisher of ``/sensors/displacement`` (itself) and one of ``/amb/command`` (its controller),
  the controller the same two, the failure injector one server of ``/inject_failure``. More is another
  graph (a second controller, a second plant, a second injector), reported once with the nodes' names
  (``foreign_participant`` events).

Reaction: found before the run's first sample, the run is refused (the plant does not start; a node logs
one error line naming the topic and the other nodes, publishes the event and exits with code 1); found
later, the event is published and recorded, the foreign messages are ignored, and the run finishes and
says it was disturbed (``ntzcb-sil run`` exits 1). docs/reliability.md has the table.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.node import Node

GRAPH_PERIOD = 0.25  # [wall s] between two publisher counts
NAME_WAIT = 1.0  # [wall s] an excess of unnamed endpoints is reported after this at the latest
UNKNOWN = "_NODE_NAME_UNKNOWN_"  # rmw's name of a node whose endpoints are known before the node
FOREIGN_PARTICIPANT = "foreign_participant"  # another graph's publisher or server seen in the graph
FOREIGN_MESSAGE = "foreign_message"  # a message of another run (identity), ignored
REFUSED = "refused"  # the plant's `stopped` when it refused to start


def ours(msg: Any, run_id: str) -> bool:
    """Whether a message with a ``std_msgs/Header`` belongs to the run ``run_id``."""
    return bool(msg.header.frame_id == run_id)


def _name(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


class GraphWatch:
    """The publishers (per topic) and service servers (per service) a node expects; :meth:`check` reports
    every new excess once, as one line naming the topic and the nodes.

    DDS discovers an endpoint before the node that owns it (``ros_discovery_info``): an excess whose nodes
    are not all named yet is held back (:attr:`pending`) for up to :data:`NAME_WAIT` seconds, then reported
    with the names known."""

    def __init__(self, node: Node, publishers: dict[str, int], services: dict[str, int] | None = None) -> None:
        self.node = node
        self.publishers = publishers
        self.services = services or {}
        self.seen: set[tuple[str, tuple[str, ...]]] = set()
        self.reported: set[str] = set()
        self._since: dict[str, float] = {}  # topic/service -> when its unnamed excess was first seen

    @property
    def pending(self) -> bool:
        """An excess seen whose report waits for the nodes' names."""
        return bool(self._since)

    def check(self) -> list[str]:
        found: list[str] = []
        for topic, expected in self.publishers.items():
            # the count first (~8 µs against ~40 µs for the endpoint infos: a realtime loop feels every check)
            infos = (self.node.get_publishers_info_by_topic(topic) if self.node.count_publishers(topic) > expected
                     else ())
            if len(infos) > expected:
                names = tuple(sorted(_name(i.node_namespace, i.node_name) for i in infos))
                found += self._new(topic, names, f"{topic} has {len(infos)} publishers ({', '.join(names)}); "
                                   f"a run has {expected}")
            else:
                self._since.pop(topic, None)
        for service, expected in self.services.items():
            n = self.node.count_services(service)
            if n > expected:
                names = tuple(sorted(_name(ns, name) for name, ns in self.node.get_node_names_and_namespaces()
                                     if any(s == service for s, _t in self._services_of(name, ns))))
                found += self._new(service, names + (UNKNOWN,) * (n - len(names)),
                                   f"{service} has {n} servers ({', '.join(names) or '?'}); a run has {expected}")
            else:
                self._since.pop(service, None)
        return found

    def _services_of(self, name: str, namespace: str) -> list[tuple[str, list[str]]]:
        try:
            return self.node.get_service_names_and_types_by_node(name, namespace)
        except Exception:  # the node left in between
            return []

    def _new(self, what: str, names: tuple[str, ...], line: str) -> list[str]:
        key = (what, names)
        if key in self.seen or what in self.reported:
            return []
        if any(UNKNOWN in n for n in names):  # wait a little for the names (ros_discovery_info)
            first = self._since.setdefault(what, time.monotonic())
            if time.monotonic() - first < NAME_WAIT:
                return []
        self._since.pop(what, None)
        self.seen.add(key)
        self.reported.add(what)
        return [f"another graph in this ROS domain: {line}"]
