"""A process's side of the record feed (:mod:`maglev_interfaces.record_feed`)."""

from __future__ import annotations

from maglev_interfaces import msgs
from maglev_interfaces.lockstep import TOPIC_DONE
from maglev_interfaces.record_feed import pack

#: steps a feed holds while they wait for a topic (the lock step keeps far fewer open)
MAX_PENDING_STEPS = 64


class RecordFeed:
    """Collects the messages a process's nodes publish in a step and, once the step has every
    topic of ``topics`` and the acknowledgement of every node of ``nodes``, publishes them as
    one feed message with ``publisher`` (a publisher of
    :data:`~maglev_interfaces.record_feed.TOPIC_RECORD_FEED`).

    The acknowledgements travel as one ``/maglev/step_done`` item at the message's end
    (``frame_id`` the nodes' names, comma separated, as :class:`~maglev_runtime.lockstep.AckBatch`
    sends them), so a step costs the process one message to the clock's process instead of its
    recorded topics plus its acknowledgements.

    A step that never gets all of them (its node found it unsafe and published nothing more)
    is dropped when a later step is sent: the recorder records only completed steps.

    Parameters
    ----------
    publisher : a publisher of ``/maglev/record_feed`` (std_msgs/UInt8MultiArray)
    topics : every topic the process's nodes publish once per step
    nodes : the nodes whose step acknowledgements the feed carries (:meth:`acks`), in the order
        their names are listed; none: the feed carries data only
    """

    def __init__(self, publisher, topics: list[str], nodes: list[str] = ()) -> None:
        if not topics:
            raise ValueError("a record feed needs at least one topic")
        self._pub = publisher
        self.topics = tuple(topics)
        self.nodes = tuple(nodes)
        self._known = frozenset(topics)
        self._pending: dict[int, list[tuple[str, bytes]]] = {}
        self._acked: dict[int, list[str]] = {}
        #: feed messages published
        self.sent = 0

    def add(self, t_ns: int, topic: str, data: bytes) -> None:
        """``topic``'s message of the step stamped ``t_ns``, as just published."""
        if topic not in self._known:
            raise ValueError(f"record feed: {topic} is none of its topics {list(self.topics)}")
        box = self._pending.setdefault(t_ns, [])
        if any(t == topic for t, _data in box):
            raise RuntimeError(f"record feed: {topic} published twice at t = {t_ns} ns")
        box.append((topic, data))
        self._send_if_complete(t_ns)

    def ack(self, t_ns: int, name: str) -> None:
        """Node ``name`` (one of ``nodes``) finished the step stamped ``t_ns``."""
        if name not in self.nodes:
            raise ValueError(f"record feed: {name} is none of its nodes {list(self.nodes)}")
        names = self._acked.setdefault(t_ns, [])
        if name in names:
            raise RuntimeError(f"record feed: {name} acknowledged t = {t_ns} ns twice")
        names.append(name)
        self._send_if_complete(t_ns)

    def acks(self) -> "FeedAcks":
        """Where ``nodes`` hand their step acknowledgements (``LockstepNode.acknowledge_with``)."""
        return FeedAcks(self)

    def _send_if_complete(self, t_ns: int) -> None:
        box = self._pending.get(t_ns, ())
        names = self._acked.get(t_ns, ())
        if len(box) < len(self.topics) or len(names) < len(self.nodes):
            open_steps = self._pending.keys() | self._acked.keys()
            if len(open_steps) > MAX_PENDING_STEPS:  # a topic that never comes: stay bounded
                self._drop(min(open_steps))
            return
        for older in [t for t in self._pending.keys() | self._acked.keys() if t <= t_ns]:
            self._drop(older)
        items = list(box)
        if names:
            items.append((TOPIC_DONE, msgs.header_cdr(t_ns, ",".join(names))))
        self._pub.publish_cdr(pack(items))
        self.sent += 1

    def _drop(self, t_ns: int) -> None:
        self._pending.pop(t_ns, None)
        self._acked.pop(t_ns, None)


class FeedAcks:
    """A process's step acknowledgements sent inside its record feed: each step's leave with the
    feed message of that step, once every node of the feed finished it (nothing to flush).
    """

    def __init__(self, feed: RecordFeed) -> None:
        self._feed = feed

    def add(self, t_ns: int, name: str) -> None:
        """Node ``name`` finished the step stamped ``t_ns``."""
        self._feed.ack(t_ns, name)

    def flush(self) -> None:
        """Nothing is held back: a complete step has been sent already."""
