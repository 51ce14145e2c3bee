"""The record feed: a process's recorded messages of one step, to the recorder as one message.

A node process publishes every data topic on its own key (the nodes that consume it, and any
ROS tool, subscribe there); the recorder needs every message of every step as well.  Subscribed
topic by topic, it costs each publishing process one more Zenoh put per topic that only the
recorder reads, and the recorder's process one delivery per message, the largest part of a
distributed run's CPU (``bench/README.md``).  A process that *feeds* the recorder publishes its
step's messages once more, together, on :data:`TOPIC_RECORD_FEED`; the recorder subscribes to
that topic instead of those topics, and Zenoh drops a put nobody subscribes to in the publisher.
The process's nodes' acknowledgement of the step (``/maglev/step_done``) rides as the feed's last
item, so the clock's process gets one message per step from it.

The feed message is a ``std_msgs/msg/UInt8MultiArray`` (any ROS 2 tool can decode it): one
``layout.dim`` per message, its ``label`` the topic and its ``size`` (= ``stride``) the length
of its CDR; ``data`` the CDR of every message, back to back.  :func:`pack` and
:meth:`FeedReader.unpack` give the bytes rosbags would (tested) without building a message
object.
"""

from __future__ import annotations

import struct
from functools import lru_cache

#: the feed's topic (a lock-step topic: reliable, keep all)
TOPIC_RECORD_FEED = "/maglev/record_feed"
#: the feed's message type
UINT8_MULTI_ARRAY = "std_msgs/msg/UInt8MultiArray"

_U32 = struct.Struct("<I")
_DIM_SIZES = struct.Struct("<II")
_CDR_LE = b"\x00\x01\x00\x00"


def _pad(n: int) -> bytes:
    """Zero bytes that align a CDR body offset ``n`` to 4 (offsets count after the header)."""
    return b"\x00" * (-n % 4)


@lru_cache(maxsize=64)
def _prefix(dims: tuple[tuple[str, int], ...]) -> bytes:
    """Everything before ``data``'s bytes: header, layout, data_offset and data's length."""
    body = bytearray(_U32.pack(len(dims)))
    for label, size in dims:
        raw = label.encode() + b"\x00"
        body += _U32.pack(len(raw)) + raw
        body += _pad(len(body))
        body += _DIM_SIZES.pack(size, size)
    body += _U32.pack(0)  # data_offset
    body += _U32.pack(sum(size for _label, size in dims))
    return _CDR_LE + bytes(body)


def pack(items: list[tuple[str, bytes]]) -> bytes:
    """The feed message of ``items`` ``(topic, cdr)`` in that order."""
    dims = tuple((topic, len(data)) for topic, data in items)
    return b"".join([_prefix(dims), *(data for _topic, data in items)])


class FeedReader:
    """Splits feed messages into ``(topic, cdr)``; remembers the last layout (a feed's layout
    does not change during a run), so a message costs one comparison and its slices.
    """

    def __init__(self) -> None:
        self._last: tuple[bytes, list[tuple[str, int, int]]] | None = None

    def unpack(self, data: bytes) -> list[tuple[str, bytes]]:
        """``[(topic, cdr), ...]`` of a feed message; ValueError if it is not one."""
        last = self._last
        if last is None or not data.startswith(last[0]):
            last = self._last = _parse(data)
        prefix, spans = last
        if len(data) != len(prefix) + (spans[-1][2] if spans else 0):
            self._last = None
            raise ValueError(f"{TOPIC_RECORD_FEED}: {len(data)} bytes do not match its layout")
        base = len(prefix)
        return [(topic, data[base + s : base + e]) for topic, s, e in spans]


def _parse(data: bytes) -> tuple[bytes, list[tuple[str, int, int]]]:
    """(prefix, [(topic, start, end) in data]) of a feed message; ValueError if malformed."""
    try:
        if data[:4] != _CDR_LE:
            raise ValueError("not little-endian CDR")
        pos, spans, at = 4, [], 0
        (n,) = _U32.unpack_from(data, pos)
        pos += 4
        for _ in range(n):
            (length,) = _U32.unpack_from(data, pos)
            raw = data[pos + 4 : pos + 4 + length]
            if len(raw) != length or not raw.endswith(b"\x00"):
                raise ValueError("a label is cut short")
            pos += 4 + length
            pos += -(pos - 4) % 4
            size, stride = _DIM_SIZES.unpack_from(data, pos)
            pos += 8
            if size != stride:
                raise ValueError("size != stride")
            spans.append((raw[:-1].decode(), at, at + size))
            at += size
        _offset, total = struct.unpack_from("<II", data, pos)
        pos += 8
    except (struct.error, ValueError) as exc:  # UnicodeDecodeError is a ValueError
        raise ValueError(f"{TOPIC_RECORD_FEED}: malformed message: {exc}") from exc
    if total != at:
        raise ValueError(f"{TOPIC_RECORD_FEED}: data holds {total} bytes, its layout {at}")
    return bytes(data[:pos]), spans
