"""The one bus interface that every node is written against.

Backends (``zenoh`` speaking the rmw_zenoh wire format, ``inproc`` for the
single-process mode, ``rclpy`` where ROS 2 is installed) implement these three
small classes.  Execution model, the same for every backend:

* callbacks never run on middleware threads: incoming samples are queued and
  delivered by :meth:`Bus.spin_once` on the thread that calls it, in arrival
  order, so a node's logic is single threaded and deterministic;
* a callback receives the raw CDR bytes (``raw=True``) or the message decoded
  with the rosbags type store (default);
* publishing never blocks on a missing subscriber; reliable publishers block
  (Zenoh ``CongestionControl.BLOCK``) instead of dropping under load.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Any, Callable


@dataclass(frozen=True)
class QoS:
    """A ROS 2 QoS profile (the subset the rmw_zenoh liveliness tokens carry).

    ``depth`` is used with ``history="keep_last"``; ``keep_all`` ignores it.
    """

    reliability: str = "reliable"  # "reliable" | "best_effort"
    durability: str = "volatile"  # "volatile" | "transient_local"
    history: str = "keep_all"  # "keep_last" | "keep_all"
    depth: int = 0

    def __post_init__(self) -> None:
        if self.reliability not in ("reliable", "best_effort"):
            raise ValueError(f"QoS.reliability must be 'reliable' or 'best_effort', got {self.reliability!r}")
        if self.durability not in ("volatile", "transient_local"):
            raise ValueError(f"QoS.durability must be 'volatile' or 'transient_local', got {self.durability!r}")
        if self.history not in ("keep_last", "keep_all"):
            raise ValueError(f"QoS.history must be 'keep_last' or 'keep_all', got {self.history!r}")
        if self.depth < 0:
            raise ValueError(f"QoS.depth must be >= 0, got {self.depth}")


#: lossless, for everything the lock-step depends on
QOS_LOCKSTEP = QoS("reliable", "volatile", "keep_all", 0)
#: what rclpy uses for /clock subscriptions: may drop by design
QOS_CLOCK = QoS("best_effort", "volatile", "keep_last", 1)
#: ordinary reliable topic for tools
QOS_DEFAULT = QoS("reliable", "volatile", "keep_last", 10)


class Publisher(abc.ABC):
    topic: str
    msg_type: str  # ROS 2 name, e.g. "sensor_msgs/msg/JointState"

    @abc.abstractmethod
    def publish_cdr(self, data: bytes) -> None:
        """Publish an already CDR-serialised message (encapsulation header included)."""

    def publish(self, msg: Any) -> None:
        """Serialise a rosbags message object and publish it."""
        from maglev_sim.msgs import serialize

        self.publish_cdr(serialize(msg, self.msg_type))


class Subscription(abc.ABC):
    topic: str
    msg_type: str


class Node(abc.ABC):
    name: str
    namespace: str

    @abc.abstractmethod
    def create_publisher(self, topic: str, msg_type: str, qos: QoS = QOS_LOCKSTEP) -> Publisher: ...

    @abc.abstractmethod
    def create_subscription(
        self,
        topic: str,
        msg_type: str,
        callback: Callable[[Any], None],
        qos: QoS = QOS_LOCKSTEP,
        raw: bool = False,
    ) -> Subscription: ...

    @abc.abstractmethod
    def destroy(self) -> None:
        """Withdraw the node, its publishers and subscriptions from the graph."""


class Bus(abc.ABC):
    """A connection to one ROS 2 graph (one domain)."""

    backend: str

    @abc.abstractmethod
    def create_node(self, name: str, namespace: str = "/") -> Node: ...

    @abc.abstractmethod
    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Deliver queued samples to their callbacks on this thread.

        Waits up to ``timeout_s`` for the first sample if none is queued.
        Returns the number of callbacks run.
        """

    @abc.abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> "Bus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
