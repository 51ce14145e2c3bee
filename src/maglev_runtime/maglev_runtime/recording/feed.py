"""A process's side of the record feed (:mod:`maglev_interfaces.record_feed`)."""

from __future__ import annotations

from maglev_interfaces.record_feed import pack

#: steps a feed holds while they wait for a topic (the lock step keeps far fewer open)
MAX_PENDING_STEPS = 64


class RecordFeed:
    """Collects the messages a process's nodes publish in a step and, once the step has every
    topic of ``topics``, publishes them as one feed message with ``publisher`` (a publisher of
    :data:`~maglev_interfaces.record_feed.TOPIC_RECORD_FEED`).

    A step that never gets all of them (its node found it unsafe and published nothing more)
    is dropped when a later step is sent: the recorder records only completed steps.

    Parameters
    ----------
    publisher : a publisher of ``/maglev/record_feed`` (std_msgs/UInt8MultiArray)
    topics : every topic the process's nodes publish once per step
    """

    def __init__(self, publisher, topics: list[str]) -> None:
        if not topics:
            raise ValueError("a record feed needs at least one topic")
        self._pub = publisher
        self.topics = tuple(topics)
        self._known = frozenset(topics)
        self._pending: dict[int, list[tuple[str, bytes]]] = {}
        #: feed messages published
        self.sent = 0

    def add(self, t_ns: int, topic: str, data: bytes) -> None:
        """``topic``'s message of the step stamped ``t_ns``, as just published."""
        if topic not in self._known:
            raise ValueError(f"record feed: {topic} is none of its topics {list(self.topics)}")
        box = self._pending.setdefault(t_ns, [])
        box.append((topic, data))
        if len(box) < len(self.topics):
            if len(self._pending) > MAX_PENDING_STEPS:  # a topic that never comes: stay bounded
                del self._pending[min(self._pending)]
            return
        del self._pending[t_ns]
        if len({topic for topic, _data in box}) < len(box):
            raise RuntimeError(f"record feed: a topic published twice at t = {t_ns} ns")
        for older in [t for t in self._pending if t < t_ns]:
            del self._pending[older]
        self._pub.publish_cdr(pack(box))
        self.sent += 1
