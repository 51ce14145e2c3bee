"""Fast CDR path for sensor_msgs/JointState with a fixed set of names.

A topic of the co-simulation carries the same names in every message, so the CDR
bytes differ only in the stamp and the numbers.  The encoder serialises a template once
with rosbags and then only patches stamp and arrays; the decoder checks that everything
but stamp and numbers equals the template byte for byte (names, frame_id, lengths) and
reads the arrays with numpy.  Both are tested bit-for-bit against rosbags.

A decoded message's arrays are read-only views of the CDR bytes (no copy; not 8-byte aligned:
CDR puts the doubles at 4 mod 8, so a consumer that needs a writable, aligned or compiled-kernel
input copies it), and the codec
remembers the last bytes object it decoded: the in-process bus hands one object to every
subscriber of a topic (three controllers read each measurement), so a codec shared by the nodes
of a process (:func:`maglev_interfaces.topics.codec`) decodes it once.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from maglev_interfaces import msgs

_STAMP = struct.Struct("<iI")
FIELDS = ("position", "velocity", "effort")


@dataclass
class DecodedJointState:
    t_ns: int
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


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
        #: (bytes, its message) of the last decode
        self._last: tuple[bytes, DecodedJointState] | None = None
        self.n = len(self.names)
        # sentinel values locate the arrays without re-implementing CDR alignment rules
        arrays = {f: np.zeros(self.n) if f in self.fields else None for f in FIELDS}
        tmpl = msgs.serialize(
            msgs.joint_state(0, self.names, frame_id=frame_id, **arrays), msgs.JOINT_STATE
        )
        self.template = bytearray(tmpl)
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
        self._check_layout()
        self._fixed = bytes(self.template)

    def _check_layout(self) -> None:
        probe = {
            f: np.arange(self.n, dtype=float) + 10.0 * (i + 1) if f in self.fields else None
            for i, f in enumerate(FIELDS)
        }
        ref = msgs.serialize(
            msgs.joint_state(123_456_789_012, self.names, **probe), msgs.JOINT_STATE
        )
        mine = self.encode(123_456_789_012, *[probe[f] for f in self.fields])
        if bytes(ref) != mine:
            raise RuntimeError("JointState fast codec layout does not reproduce rosbags' CDR")

    def encode(self, t_ns: int, *arrays: np.ndarray) -> bytes:
        """CDR bytes for stamp ``t_ns`` and one array per field in ``self.fields`` (each (n,))."""
        buf = bytearray(self.template)
        _STAMP.pack_into(buf, 4, int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000))
        for f, a in zip(self.fields, arrays):
            a = np.ascontiguousarray(a, dtype="<f8")
            if a.shape != (self.n,):
                raise ValueError(f"{f}: expected shape ({self.n},), got {a.shape}")
            o = self.offsets[f]
            buf[o : o + 8 * self.n] = memoryview(a).cast("B")  # no intermediate bytes
        return bytes(buf)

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
        empty = np.zeros(0)
        empty.flags.writeable = False
        out = {}
        for f in FIELDS:
            if f in self.fields:
                out[f] = np.frombuffer(data, dtype="<f8", count=self.n, offset=self.offsets[f])
            else:
                out[f] = empty
        msg = DecodedJointState(
            sec * 1_000_000_000 + nsec, self.names, out["position"], out["velocity"], out["effort"]
        )
        self._last = (data, msg)
        return msg
