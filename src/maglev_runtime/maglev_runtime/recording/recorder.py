"""Recorder: subscribes over a Bus (raw CDR) and writes every message to MCAP.

Log time is the message's sim time, read straight from the CDR bytes: for a
message whose first field is ``std_msgs/Header`` or ``builtin_interfaces/Time``
(JointState, DiagnosticArray, Clock, ...), ``sec``/``nanosec`` are the 8 bytes
after the 4-byte encapsulation header.  Messages without a stamp (e.g.
MarkerArray) get the latest sim time the recorder has seen on any topic.
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any, Iterable

from maglev_interfaces.msgs import typestore
from maglev_runtime.bus.base import Bus, QoS
from maglev_runtime.recording.mcap_writer import RunWriter, default_qos

_STAMP_TYPES = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")
_LE = struct.Struct("<iI")
_BE = struct.Struct(">iI")


@lru_cache(maxsize=None)
def is_stamped_first(msg_type: str) -> bool:
    """True when the type's first field is a Header or a Time (so the stamp leads the CDR)."""
    fields = typestore().fielddefs[msg_type][1]
    if not fields:
        return False
    _name, (kind, ref) = fields[0]
    # rosbags: kind 2 = NAME (a nested message type); ref is its type name
    return int(kind) == 2 and ref in _STAMP_TYPES


def stamp_ns_from_cdr(cdr: bytes) -> int:
    """Sim time [ns] of a stamped-first CDR message (encapsulation header included)."""
    sec, nsec = (_LE if cdr[1] & 1 else _BE).unpack_from(cdr, 4)
    return sec * 1_000_000_000 + nsec


class Recorder:
    """Record topics from a Bus into a :class:`McapRunWriter`.

    Parameters
    ----------
    bus
        Any backend.  With ``topics=None`` the recorder taps the bus where the backend
        can (in-process: it sees every publication), else subscribes to what the bus's
        graph shows (:meth:`discover`).
    writer
        Open writer; the recorder does not own it (close it yourself, or use
        :meth:`close` which closes both).
    topics
        ``[(topic, msg_type), ...]`` to subscribe to; ``None`` for everything.
    qos
        Offered QoS per topic as stored in the file (default: best effort for
        ``/clock``, lock-step reliable otherwise).  Also used for our
        subscriptions.
    node_name
        Name of the recorder's node on the bus.
    """

    def __init__(
        self,
        bus: Bus,
        writer: RunWriter,
        topics: Iterable[tuple[str, str]] | None = None,
        qos: dict[str, QoS] | None = None,
        node_name: str = "maglev_recorder",
    ) -> None:
        self.bus = bus
        self.writer = writer
        self._qos = dict(qos or {})
        self._node = bus.create_node(node_name)
        self._subs: dict[str, Any] = {}
        self._tap = None
        self.last_t_ns = 0
        self.count = 0
        if topics is None:
            if bus.add_tap(self._on_tap):
                self._tap = self._on_tap
            else:
                self.discover()
        else:
            for topic, msg_type in topics:
                self.subscribe(topic, msg_type)

    @property
    def topics(self) -> list[str]:
        """Topics subscribed to (sorted)."""
        return sorted(self._subs)

    def qos_for(self, topic: str, msg_type: str) -> QoS:
        return self._qos.get(topic) or default_qos(topic, msg_type)

    def subscribe(self, topic: str, msg_type: str, qos: QoS | None = None) -> None:
        """Add one topic (idempotent); ``qos`` is the publisher's offered QoS if known."""
        if topic in self._subs:
            return
        if qos is not None and topic not in self._qos:
            self._qos[topic] = qos
        qos = self.qos_for(topic, msg_type)
        self.writer.add_topic(topic, msg_type, qos)
        self._subs[topic] = self._node.create_subscription(
            topic,
            msg_type,
            lambda data, _t=topic, _m=msg_type: self.record_cdr(_t, _m, data),
            qos=qos,
            raw=True,
        )

    def discover(self) -> int:
        """Subscribe to every published topic the bus's graph shows; returns how many were added.

        The graph carries the publishers' offered QoS (zenoh: from their liveliness tokens).
        Call it again to pick up late publishers.  Topics with several types or types unknown
        to the type store are skipped.
        """
        g = self.bus.graph()
        n = 0
        for topic in g.topics():
            pubs = g.publishers(topic)
            types = sorted({e.msg_type for e in pubs})
            if (
                pubs
                and topic not in self._subs
                and len(types) == 1
                and types[0] in typestore().types
            ):
                self.subscribe(topic, types[0], pubs[0].qos)
                n += 1
        return n

    def _on_tap(self, topic: str, msg_type: str, data: bytes) -> None:
        self.record_cdr(topic, msg_type, data)

    def record_cdr(self, topic: str, msg_type: str, data: bytes) -> None:
        """Write a message, its log time taken from its stamp (or the latest sim time if
        unstamped).
        """
        Recorder.record_many(self, ((topic, msg_type, data),))

    def record_many(self, items) -> None:
        """Write ``(topic, msg_type, data)`` items as one batch, each as :meth:`record_cdr`
        would.
        """
        batch = self._timed(items)
        self.writer.write_many(batch)
        self.count += len(batch)

    def _timed(self, items) -> list[tuple[str, str, bytes, int, None]]:
        """``(topic, msg_type, data)`` items as the writer's items, each at its log time (its
        stamp, or the latest sim time if unstamped); registers a topic new to the file.
        """
        batch = []
        for topic, msg_type, data in items:
            if is_stamped_first(msg_type):
                t = stamp_ns_from_cdr(data)
                if t > self.last_t_ns:
                    self.last_t_ns = t
            else:
                t = self.last_t_ns
            if topic not in self._subs and not self.writer.has_topic(topic):
                self.writer.add_topic(topic, msg_type, self.qos_for(topic, msg_type))
            batch.append((topic, msg_type, bytes(data), t, None))
        return batch

    def record(self, topic: str, msg_type: str, cdr: bytes, t_ns: int) -> None:
        """Direct in-process path: write ``cdr`` at sim time ``t_ns`` without the bus."""
        if t_ns > self.last_t_ns:
            self.last_t_ns = t_ns
        if not self.writer.has_topic(topic):
            self.writer.add_topic(topic, msg_type, self.qos_for(topic, msg_type))
        self.writer.write(topic, msg_type, cdr, t_ns)
        self.count += 1

    def stop(self) -> None:
        """Stop receiving (the writer stays open)."""
        if self._tap is not None:
            self.bus.remove_tap(self._tap)
            self._tap = None
        self._node.destroy()
        self._subs.clear()

    def close(self) -> None:
        """Stop and close the writer."""
        self.stop()
        self.writer.close()

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
