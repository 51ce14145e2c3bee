"""Fast CDR path for sensor_msgs/JointState with a fixed set of names.

A topic of the co-simulation carries the same names in every message, so the CDR
bytes differ only in the stamp and the numbers.  The encoder serialises a template once
with rosbags and then joins its fixed pieces with the stamp and the arrays' bytes; the decoder
checks that everything but stamp and numbers equals the template byte for byte (names,
frame_id, lengths), reads the bytes that hold all arrays as one array of doubles (the fields are
views of it) and proves the message finite with one reduction over it (``finite``, which the
lock-step's validator trusts).  Both are tested bit-for-bit against rosbags.  Measured alone
(three arrays of 17): encode 2.6 -> 1.3 us, decode and validate 7.4 -> 4.8 us.

A decoded message's arrays are read-only views of the CDR bytes (no copy; not 8-byte aligned:
CDR puts the doubles at 4 mod 8, so a consumer that needs a writable, aligned or compiled-kernel
input copies it), and the codec
remembers the last bytes object it decoded: the in-process bus hands one object to every
subscriber of a topic (three controllers read each measurement), so a codec shared by the nodes
of a process (:func:`maglev_interfaces.topics.codec`) decodes it once.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from maglev_interfaces import msgs

_STAMP = struct.Struct("<iI")
_F8 = np.dtype("<f8")
FIELDS = ("position", "velocity", "effort")


@dataclass
class DecodedJointState:
    t_ns: int
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    #: True only if every number of the message is finite (False: unknown, check the arrays)
    finite: bool = False


class JointStateCodec:
    """Encoder/decoder of one JointState topic layout.

    Parameters
    ----------
    names : the joint names (fixed for the topic)
    fields : which of position/velocity/effort are filled (the others are empty)
    frame_id : header.frame_id
    """

    def __init__(
        self, names: list[str], fields: tuple[str, ...] = ("position",), frame_id: str = ""
    ) -> None:
        for f in fields:
            if f not in FIELDS:
                raise ValueError(f"unknown JointState field {f!r}")
        self.names = list(names)
        self.fields = tuple(f for f in FIELDS if f in fields)
        self.frame_id = frame_id
        #: (bytes, its message) of the last decode
        self._last: tuple[bytes, DecodedJointState] | None = None
        self.n = len(self.names)
        self._shape = (self.n,)
        # sentinel values locate the arrays without re-implementing CDR alignment rules
        arrays = {f: np.zeros(self.n) if f in self.fields else None for f in FIELDS}
        tmpl = msgs.serialize(
            msgs.joint_state(0, self.names, frame_id=frame_id, **arrays), msgs.JOINT_STATE
        )
        #: the message with stamp 0 and zero arrays: every byte but those is fixed for the topic
        self._fixed = bytes(tmpl)
        self.offsets: dict[str, int] = {}
        self.count_offsets: dict[str, int] = {}
        pos = len(tmpl)
        # arrays are laid out position, velocity, effort at the end: walk back from the end
        for f in reversed(FIELDS):
            size = 8 * (self.n if f in self.fields else 0)
            pos -= size
            self.offsets[f] = pos
            # the uint32 count precedes, possibly with alignment padding before the doubles
            pos -= 4
            while pos > 0 and struct.unpack_from("<I", tmpl, pos)[0] != (
                self.n if f in self.fields else 0
            ):
                pos -= 1
            self.count_offsets[f] = pos
        self._pieces = self._fixed_pieces(self._fixed)
        self._check_layout()
        self._numbers = self._numbers_region()
        self._empty = np.zeros(0)
        self._empty.flags.writeable = False

    def _fixed_pieces(self, tmpl: bytes) -> tuple[bytes, bytes, tuple[bytes, ...]]:
        """The template's bytes around the stamp and the filled arrays: (before the stamp,
        between the stamp and the first array, what follows each array).
        """
        if not self.fields:
            return tmpl[:4], tmpl[12:], ()
        starts = [self.offsets[f] for f in self.fields]
        ends = [o + 8 * self.n for o in starts]
        after = tuple(tmpl[e:s] for e, s in zip(ends, starts[1:] + [len(tmpl)]))
        return tmpl[:4], tmpl[12 : starts[0]], after

    def _numbers_region(self) -> tuple[int, int, dict[str, int]]:
        """(byte offset, doubles, {field: its first double in the region}) of the region that
        holds every filled array, read as one array of doubles.

        Between two arrays lie only element counts (uint32) and zero padding.  Read as a
        little-endian double, such an 8-byte slot is zero, subnormal, or (a count in its upper
        half: the layout position + effort) a normal number below 1e-300; it is finite unless a
        count reached 0x7FF00000.  So the region's numbers are all finite exactly when the
        arrays' are.  (A sender whose padding is not zero at worst makes the region look
        non-finite: the arrays are checked then.)
        """
        if not self.fields:
            return 0, 0, {}
        start = self.offsets[self.fields[0]]
        count = (len(self._fixed) - start) // 8
        return start, count, {f: (self.offsets[f] - start) // 8 for f in self.fields}

    def _check_layout(self) -> None:
        probe = {
            f: np.arange(self.n, dtype=float) + 10.0 * (i + 1) if f in self.fields else None
            for i, f in enumerate(FIELDS)
        }
        ref = msgs.serialize(
            msgs.joint_state(123_456_789_012, self.names, frame_id=self.frame_id, **probe),
            msgs.JOINT_STATE,
        )
        mine = self.encode(123_456_789_012, *[probe[f] for f in self.fields])
        if bytes(ref) != mine:
            raise RuntimeError("JointState fast codec layout does not reproduce rosbags' CDR")

    def encode(self, t_ns: int, *arrays: np.ndarray) -> bytes:
        """CDR bytes for stamp ``t_ns`` and one array per field in ``self.fields`` (each (n,)).

        The message is the template's fixed pieces joined with the stamp and the arrays' bytes
        (one copy of each array; 1.3 us for three arrays of 17, against 2.6 us patching a copy
        of the template).
        """
        head, names, after = self._pieces
        if len(arrays) != len(after):
            raise ValueError(
                f"expected {len(after)} arrays ({', '.join(self.fields)}), got {len(arrays)}"
            )
        parts = [head, _STAMP.pack(int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000)), names]
        for f, a, tail in zip(self.fields, arrays, after):
            if type(a) is not np.ndarray or a.dtype != _F8 or a.shape != self._shape:
                a = np.ascontiguousarray(a, dtype=_F8)
                if a.shape != self._shape:
                    raise ValueError(f"{f}: expected shape ({self.n},), got {a.shape}")
            parts += (a.tobytes(), tail)  # C order, also of a strided view
        return b"".join(parts)

    def matches(self, data: bytes) -> bool:
        """True when ``data`` has this layout (same names, frame_id and array lengths).

        Compares every byte between the stamp and the first array's element count (frame_id,
        names) and the three element counts; alignment padding and the numbers are not compared.
        """
        if len(data) != len(self._fixed) or data[:4] != self._fixed[:4]:
            return False
        fx = self._fixed
        first = self.count_offsets["position"] + 4
        if data[12:first] != fx[12:first]:
            return False
        return all(data[o : o + 4] == fx[o : o + 4] for o in self.count_offsets.values())

    def decode(self, data: bytes) -> DecodedJointState:
        """Stamp and arrays (read-only views of ``data``); raises ValueError when the message does
        not have this layout.  The bytes object decoded last gives the same message again.
        """
        last = self._last
        if last is not None and last[0] is data:
            return last[1]
        if type(data) is not bytes:  # views of an immutable object only (a copy otherwise)
            data = bytes(data)
        if not self.matches(data):
            raise ValueError(
                "JointState does not match the topic contract (names, frame_id or lengths)"
            )
        sec, nsec = _STAMP.unpack_from(data, 4)
        start, count, first = self._numbers
        region = np.frombuffer(data, dtype="<f8", count=count, offset=start)
        n, empty = self.n, self._empty
        out = [region[first[f] : first[f] + n] if f in first else empty for f in FIELDS]
        # one reduction: a finite sum proves every number finite (an overflow proves nothing)
        finite = math.isfinite(np.add.reduce(region)) if count else True
        msg = DecodedJointState(sec * 1_000_000_000 + nsec, self.names, *out, finite)
        self._last = (data, msg)
        return msg


class CdrBlock:
    """Several fixed-layout JointState messages in one buffer, encoded in place, all with one
    stamp (a step's messages).

    The buffer holds every codec's template once, back to back; :meth:`put` writes a message's
    arrays over its template and :meth:`data` every message's stamp (the other bytes never
    change), so a step's messages cost one copy of each array, no join, and leave the process
    as one object.  A message's bytes equal :meth:`JointStateCodec.encode`'s for the same stamp
    and arrays (tested).

    Parameters
    ----------
    codecs : {topic: codec} in the order the messages lie in the buffer
    """

    def __init__(self, codecs: dict[str, JointStateCodec]) -> None:
        parts, spans, start = [], [], 0
        for topic, c in codecs.items():
            parts.append(c._fixed)
            spans.append((topic, start, len(c._fixed)))
            start += len(c._fixed)
        self.buf = bytearray(b"".join(parts))
        #: ``((topic, start, size), ...)``: where each message lies in :meth:`data`
        self.layout: tuple[tuple[str, int, int], ...] = tuple(spans)
        self._stamps = tuple(s + 4 for _t, s, _n in spans)
        self._puts: dict[str, tuple[tuple[np.ndarray, ...], tuple[int], tuple[str, ...]]] = {}
        for (topic, s, _n), c in zip(spans, codecs.values()):
            views = tuple(
                np.frombuffer(self.buf, dtype=_F8, count=c.n, offset=s + c.offsets[f])
                for f in c.fields
            )  # writable, unaligned views of the buffer's doubles
            self._puts[topic] = (views, c._shape, c.fields)

    def put(self, topic: str, *arrays: np.ndarray) -> None:
        """Write ``topic``'s arrays (as for :meth:`JointStateCodec.encode`) into its message."""
        views, shape, fields = self._puts[topic]
        if len(arrays) != len(views):
            raise ValueError(
                f"{topic}: expected {len(views)} arrays ({', '.join(fields)}), got {len(arrays)}"
            )
        for v, a, f in zip(views, arrays, fields):
            if type(a) is not np.ndarray or a.shape != shape:
                a = np.asarray(a, dtype=_F8)
                if a.shape != shape:  # no broadcasting: a scalar is not an array of n
                    raise ValueError(f"{topic} {f}: expected shape {shape}, got {a.shape}")
            v[...] = a

    def data(self, t_ns: int) -> bytes:
        """Every message stamped ``t_ns``: the buffer's bytes (a copy)."""
        sec, nsec = int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000)
        pack, buf = _STAMP.pack_into, self.buf
        for at in self._stamps:
            pack(buf, at, sec, nsec)
        return bytes(buf)
