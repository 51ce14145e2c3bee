"""A process's side of the record feed (:mod:`maglev_interfaces.record_feed`)."""

from __future__ import annotations

from typing import Sequence

from maglev_interfaces import msgs
from maglev_interfaces.lockstep import TOPIC_DONE, AcknowledgementLost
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

    def __init__(self, publisher, topics: Sequence[str], nodes: Sequence[str] = ()) -> None:
        if not topics:
            raise ValueError("a record feed needs at least one topic")
        for what, names in (("topic", topics), ("node", nodes)):
            twice = sorted({n for n in names if list(names).count(n) > 1})
            if twice:
                raise ValueError(f"record feed: {what}(s) {', '.join(twice)} given twice")
        self._pub = publisher
        self.topics = tuple(topics)
        self.nodes = tuple(nodes)
        self._known = frozenset(topics)
        #: t_ns -> the step's messages so far, in publication order
        self._pending: dict[int, dict[str, bytes]] = {}
        #: t_ns -> the nodes that finished the step so far
        self._acked: dict[int, list[str]] = {}
        #: feed messages published
        self.sent = 0

    def add(self, t_ns: int, topic: str, data: bytes) -> None:
        """``topic``'s message of the step stamped ``t_ns``, as just published."""
        if topic not in self._known:
            raise ValueError(f"record feed: {topic} is none of its topics {list(self.topics)}")
        box = self._pending.setdefault(t_ns, {})
        if topic in box:
            raise RuntimeError(f"record feed: {topic} published twice at t = {t_ns} ns")
        box[topic] = data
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
        box = self._pending.get(t_ns, {})
        names = self._acked.get(t_ns, ())
        if self.nodes and len(names) == len(self.nodes) and len(box) < len(self.topics):
            # every node is done with the step: what has not come never will
            missing = ", ".join(t for t in self.topics if t not in box)
            self._drop(t_ns, t_ns)
            raise AcknowledgementLost(
                f"record feed: {', '.join(names)} finished the step at t = {t_ns} ns without "
                f"publishing {missing}"
            )
        if len(box) < len(self.topics) or len(names) < len(self.nodes):
            # stay bounded; more open steps than the lock step's window cannot happen in a run
            # (its nodes depend on each other every step): dropping an acknowledged one raises
            if max(len(self._pending), len(self._acked)) > MAX_PENDING_STEPS:
                self._drop(min(self._pending.keys() | self._acked.keys()), t_ns)
            return
        for older in [t for t in self._pending.keys() | self._acked.keys() if t <= t_ns]:
            self._drop(older, t_ns)
        items = list(box.items())
        if names:
            items.append((TOPIC_DONE, msgs.header_cdr(t_ns, ",".join(names))))
        self._pub.publish_cdr(pack(items))
        self.sent += 1

    def _drop(self, t_ns: int, now_ns: int) -> None:
        """Forget the step stamped ``t_ns`` (at the step stamped ``now_ns``).  A step that never
        completes has no acknowledgement (its node found it unsafe and stopped); one that has
        would silently stall the clock, so it is an error naming what the step lacks.
        """
        box, names = self._pending.pop(t_ns, {}), self._acked.pop(t_ns, [])
        if names and t_ns != now_ns:
            missing = [t for t in self.topics if t not in box] or [
                n for n in self.nodes if n not in names
            ]
            raise AcknowledgementLost(
                f"record feed: the step at t = {t_ns} ns was acknowledged by {', '.join(names)} "
                f"but never got {', '.join(missing)} (now at t = {now_ns} ns)"
            )


class FeedAcks:
    """A process's step acknowledgements sent inside its record feed: each step's leave with the
    feed message of that step, once every node of the feed finished it.
    """

    def __init__(self, feed: RecordFeed) -> None:
        self._feed = feed

    def add(self, t_ns: int, name: str) -> None:
        """Node ``name`` finished the step stamped ``t_ns``."""
        self._feed.ack(t_ns, name)

    def flush(self) -> None:
        """Nothing to send: a step leaves as soon as it is complete, and an incomplete one
        cannot leave (the clock would count acknowledgements of a step not recorded).
        """


class Relay:
    """A node of another process whose per-step topics this process receives: each message goes
    into ``feed`` as received, and once every one of ``topics`` of a step is in, the node's
    acknowledgement of that step (it publishes its topics last in a step, so their arrival
    proves the step done: :class:`~maglev_runtime.lockstep.RelayedAcks`).

    The relayed node's process then sends nothing but its topics: no feed message, no
    acknowledgement.  Hand :meth:`add` to the receiving nodes (``LockstepNode.tap``).

    Parameters
    ----------
    feed : this process's record feed; ``name`` among its nodes, ``topics`` among its topics
    name : the relayed node
    topics : every topic it publishes once per step
    """

    def __init__(self, feed: RecordFeed, name: str, topics: Sequence[str]) -> None:
        missing = [t for t in topics if t not in feed.topics]
        if not topics or missing or name not in feed.nodes:
            raise ValueError(
                f"relay of {name}: the record feed must carry the node ({list(feed.nodes)}) and "
                f"its topics {list(topics)} (missing {missing})"
            )
        self._feed, self.name, self.topics = feed, name, frozenset(topics)
        #: t_ns -> how many of its topics of the step are in so far (until all are)
        self._got: dict[int, int] = {}

    def add(self, t_ns: int, topic: str, data: bytes) -> None:
        """``topic``'s message of the step stamped ``t_ns``, as received."""
        if topic not in self.topics:
            raise ValueError(f"relay of {self.name}: {topic} is none of {sorted(self.topics)}")
        self._feed.add(t_ns, topic, data)
        got = self._got.pop(t_ns, 0) + 1
        if got < len(self.topics):
            self._got[t_ns] = got
        else:
            self._feed.ack(t_ns, self.name)
