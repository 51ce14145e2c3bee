"""In-process bus for ``--mode single``: the same nodes and messages, no sockets.

Publishing serialises to CDR exactly as the networked backends do (so the
recorded bytes are identical) and appends to one FIFO; :meth:`spin_once`
drains it.  Delivery order is publication order, which makes single-process
runs deterministic.
"""
from __future__ import annotations

from collections import defaultdict, deque
from typing import Any, Callable

from maglev_sim.bus.base import QOS_LOCKSTEP, Bus, Node, Publisher, QoS, Subscription


class _InprocPublisher(Publisher):
    def __init__(self, bus: "InprocBus", topic: str, msg_type: str, qos: QoS) -> None:
        self._bus, self.topic, self.msg_type, self.qos = bus, topic, msg_type, qos

    def publish_cdr(self, data: bytes) -> None:
        self._bus._deliver(self.topic, self.msg_type, bytes(data))


class _InprocSubscription(Subscription):
    def __init__(self, topic: str, msg_type: str, callback: Callable[[Any], None], raw: bool) -> None:
        self.topic, self.msg_type, self.callback, self.raw = topic, msg_type, callback, raw
        self.active = True


class _InprocNode(Node):
    def __init__(self, bus: "InprocBus", name: str, namespace: str) -> None:
        self._bus, self.name, self.namespace = bus, name, namespace
        self._subs: list[_InprocSubscription] = []

    def create_publisher(self, topic: str, msg_type: str, qos: QoS = QOS_LOCKSTEP) -> Publisher:
        return _InprocPublisher(self._bus, topic, msg_type, qos)

    def create_subscription(self, topic, msg_type, callback, qos=QOS_LOCKSTEP, raw=False):
        sub = _InprocSubscription(topic, msg_type, callback, raw)
        self._bus._subs[topic].append(sub)
        self._subs.append(sub)
        return sub

    def destroy(self) -> None:
        for sub in self._subs:
            sub.active = False
            self._bus._subs[sub.topic].remove(sub)
        self._subs.clear()
        self._bus._nodes.pop((self.namespace, self.name), None)


class InprocBus(Bus):
    backend = "inproc"

    def __init__(self) -> None:
        self._subs: dict[str, list[_InprocSubscription]] = defaultdict(list)
        self._queue: deque[tuple[_InprocSubscription, bytes]] = deque()
        self._nodes: dict[tuple[str, str], _InprocNode] = {}
        #: optional tap that sees every publication (topic, msg_type, cdr): the recorder
        self.taps: list[Callable[[str, str, bytes], None]] = []

    def create_node(self, name: str, namespace: str = "/") -> Node:
        key = (namespace, name)
        if key in self._nodes:
            raise ValueError(f"a node named {namespace.rstrip('/')}/{name} already exists on this bus")
        node = _InprocNode(self, name, namespace)
        self._nodes[key] = node
        return node

    def node_names(self) -> list[str]:
        return sorted(f"{ns.rstrip('/')}/{n}" for ns, n in self._nodes)

    def _deliver(self, topic: str, msg_type: str, data: bytes) -> None:
        for sub in self._subs.get(topic, ()):
            if sub.msg_type != msg_type:
                raise TypeError(f"topic {topic} carries {msg_type}, subscriber expects {sub.msg_type}")
            self._queue.append((sub, data))
        for tap in self.taps:
            tap(topic, msg_type, data)

    def spin_once(self, timeout_s: float = 0.0) -> int:
        from maglev_sim.msgs import deserialize

        n = 0
        while self._queue:
            sub, data = self._queue.popleft()
            if not sub.active:
                continue
            sub.callback(data if sub.raw else deserialize(data, sub.msg_type))
            n += 1
        return n

    def close(self) -> None:
        for node in list(self._nodes.values()):
            node.destroy()
        self._queue.clear()
