"""Thin rclpy backend, used where a ROS 2 (Jazzy) install can be imported (any RMW).

Messages stay rosbags objects / CDR bytes on our side: publishers send the
serialised bytes (rclpy ``Publisher.publish(bytes)`` calls ``publish_raw``),
subscriptions are created with ``raw=True`` and get the serialised bytes,
which carry the same 4-byte CDR encapsulation header rosbags produces.  The
rclpy message class is only needed to name the type
(``rosidl_runtime_py.utilities.get_message``).

Callbacks run inside ``SingleThreadedExecutor.spin_once`` on the caller's
thread, so the :class:`~maglev_sim.bus.base.Bus` execution model holds.

Not run here (no rclpy on this machine): written against the rclpy Jazzy API
(``rclpy.init(context=, domain_id=)``, ``Node(..., context=, namespace=)``,
``create_subscription(..., raw=True)``, ``Publisher.publish(bytes)``,
``get_node_names_and_namespaces``); its tests skip without rclpy.
"""
from __future__ import annotations

import time
from typing import Callable

from maglev_sim.bus.base import QOS_LOCKSTEP, Bus, Node, Publisher, QoS, Subscription


def to_rclpy_qos(qos: QoS):
    """Our QoS -> ``rclpy.qos.QoSProfile``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE if qos.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE if qos.durability == "volatile" else DurabilityPolicy.TRANSIENT_LOCAL,
        history=HistoryPolicy.KEEP_ALL if qos.history == "keep_all" else HistoryPolicy.KEEP_LAST,
        depth=max(qos.depth, 1),
    )


def _msg_class(msg_type: str):
    from rosidl_runtime_py.utilities import get_message

    return get_message(msg_type)


class _RclpyPublisher(Publisher):
    def __init__(self, node: "_RclpyNode", topic: str, msg_type: str, qos: QoS) -> None:
        self.topic, self.msg_type, self.qos = topic, msg_type, qos
        self._pub = node._node.create_publisher(_msg_class(msg_type), topic, to_rclpy_qos(qos))

    def publish_cdr(self, data: bytes) -> None:
        self._pub.publish(bytes(data))

    def subscriber_count(self) -> int:
        return self._pub.get_subscription_count()

    def wait_for_subscribers(self, timeout_s: float, count: int = 1) -> bool:
        deadline = time.monotonic() + timeout_s
        while self.subscriber_count() < count:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True


class _RclpySubscription(Subscription):
    def __init__(self, node: "_RclpyNode", topic, msg_type, callback, qos: QoS, raw: bool) -> None:
        self.topic, self.msg_type, self.callback, self.raw = topic, msg_type, callback, raw
        self.received = 0
        bus = node._bus

        def on_raw(data: bytes) -> None:
            bus._ran += 1
            self.received += 1
            if raw:
                callback(bytes(data))
            else:
                from maglev_sim.msgs import deserialize

                callback(deserialize(bytes(data), msg_type))

        self._sub = node._node.create_subscription(_msg_class(msg_type), topic, on_raw, to_rclpy_qos(qos), raw=True)


class _RclpyNode(Node):
    def __init__(self, bus: "RclpyBus", name: str, namespace: str) -> None:
        from rclpy.node import Node as RosNode

        self._bus, self.name, self.namespace = bus, name, namespace
        self._node = RosNode(name, namespace=namespace, context=bus._context)
        bus._executor.add_node(self._node)

    def create_publisher(self, topic: str, msg_type: str, qos: QoS = QOS_LOCKSTEP) -> _RclpyPublisher:
        return _RclpyPublisher(self, topic, msg_type, qos)

    def create_subscription(self, topic, msg_type, callback, qos=QOS_LOCKSTEP, raw=False) -> _RclpySubscription:
        return _RclpySubscription(self, topic, msg_type, callback, qos, raw)

    def destroy(self) -> None:
        if self._node is not None:
            self._bus._executor.remove_node(self._node)
            self._node.destroy_node()
            self._node = None
            self._bus._nodes.pop((self.namespace, self.name), None)


class RclpyBus(Bus):
    """One rclpy context (its own ``domain_id``) with a single-threaded executor."""

    backend = "rclpy"

    def __init__(self, domain_id: int | None = None, args: list[str] | None = None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from maglev_sim.bus.zenoh_backend import resolve_domain_id

        self.domain_id = resolve_domain_id(domain_id)
        self._context = rclpy.Context()
        rclpy.init(args=args, context=self._context, domain_id=self.domain_id)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._nodes: dict[tuple[str, str], _RclpyNode] = {}
        self._ran = 0
        self._watchers: list[Callable[[str, str], None]] = []
        self._known_nodes: set[str] = set()
        self._graph_node = None

    def create_node(self, name: str, namespace: str = "/") -> _RclpyNode:
        if (namespace, name) in self._nodes:
            raise ValueError(f"a node named {namespace.rstrip('/')}/{name} already exists on this bus")
        node = _RclpyNode(self, name, namespace)
        self._nodes[(namespace, name)] = node
        return node

    def spin_once(self, timeout_s: float | None = 0.0) -> int:
        """Run ready callbacks: wait up to ``timeout_s`` for the first, then drain what is ready."""
        start = self._ran
        self._poll_graph()
        if not self._nodes:
            if timeout_s:
                time.sleep(timeout_s)
            return 0
        self._executor.spin_once(timeout_sec=timeout_s)
        while True:
            before = self._ran
            self._executor.spin_once(timeout_sec=0.0)
            if self._ran == before:
                break
        return self._ran - start

    def _any_node(self):
        if self._nodes:
            return next(iter(self._nodes.values()))._node
        if self._graph_node is None:
            from rclpy.node import Node as RosNode

            self._graph_node = RosNode("_maglev_graph", context=self._context)
        return self._graph_node

    def node_fqns(self) -> list[str]:
        """Fully qualified names of all nodes in the ROS graph."""
        pairs = self._any_node().get_node_names_and_namespaces()
        return sorted(ns.rstrip("/") + "/" + n for n, ns in pairs)

    def topics(self) -> dict[str, list[str]]:
        return {t: sorted(ts) for t, ts in sorted(self._any_node().get_topic_names_and_types())}

    def watch_nodes(self, callback: Callable[[str, str], None]) -> None:
        """``callback(event, node_fqn)`` on "up"/"down", polled from :meth:`spin_once`."""
        self._watchers.append(callback)

    def _poll_graph(self) -> None:
        if not self._watchers:
            return
        now = set(self.node_fqns())
        for fqn in sorted(now - self._known_nodes):
            for w in self._watchers:
                w("up", fqn)
        for fqn in sorted(self._known_nodes - now):
            for w in self._watchers:
                w("down", fqn)
        self._known_nodes = now

    def close(self) -> None:
        import rclpy

        for node in list(self._nodes.values()):
            node.destroy()
        if self._graph_node is not None:
            self._graph_node.destroy_node()
        self._executor.shutdown()
        rclpy.shutdown(context=self._context)
