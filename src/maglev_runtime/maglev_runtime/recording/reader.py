"""Read recorded runs back, including files cut short by a crash or SIGKILL.

One linear pass over the records frames each record itself (opcode, length)
and stops at the first record that does not fit in the file, so a truncated
file yields every complete chunk; chunk CRCs are checked so a torn chunk is
never half-decoded.  A complete file additionally yields its summary
(statistics, chunk indexes) and the rosbag2 metadata record.

Messages are kept as raw CDR and decoded lazily; :meth:`RunData.joint_state`
turns a JointState topic into numpy arrays without per-message deserialisation
when every message shares one byte layout (same names, same vector lengths),
which is what our nodes publish.
"""

from __future__ import annotations

import io
import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import breakup_chunk

from maglev_interfaces.msgs import JOINT_STATE, deserialize
from maglev_runtime.bus.base import QoS
from maglev_runtime.recording.mcap_writer import qos_from_rosbag2

MAGIC = b"\x89MCAP0\r\n"

_READERS = {
    Opcode.HEADER: Header.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.MESSAGE_INDEX: MessageIndex.read,
    Opcode.METADATA: Metadata.read,
    Opcode.STATISTICS: Statistics.read,
    Opcode.DATA_END: DataEnd.read,
    Opcode.FOOTER: Footer.read,
}


@dataclass
class ScanState:
    """What one linear pass over an MCAP file found."""

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    statistics: Statistics | None = None
    chunk_indexes: list[ChunkIndex] = field(default_factory=list)
    message_index_count: int = 0
    chunk_count: int = 0
    complete: bool = False  # footer and closing magic present
    truncated_at: int | None = None  # byte offset of the first incomplete record
    corrupt_chunks: int = 0


def iter_messages(
    path: str | os.PathLike, state: ScanState | None = None, topics=None
) -> Iterator[tuple[Channel, Message]]:
    """Yield ``(channel, message)`` in file order, tolerating a truncated tail.

    Parameters
    ----------
    path
        MCAP file.
    state
        Filled in as the scan proceeds (schemas, channels, metadata, and for a
        complete file statistics and indexes).
    topics
        Optional collection of topic names to yield; others are skipped.
    """
    st = state if state is not None else ScanState()
    wanted = set(topics) if topics is not None else None
    for out in _scan(Path(path), st):
        if wanted is None or out[0].topic in wanted:
            yield out


def _records(path: Path, st: ScanState):
    """The top-level records of the file in order; stops (noting where) at a truncated tail."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        if f.read(8) != MAGIC:
            raise ValueError(f"{path} is not an MCAP file (bad magic)")
        pos = 8
        while True:
            head = f.read(9)
            op, length = struct.unpack("<BQ", head) if len(head) == 9 else (None, 0)
            if op is None or pos + 9 + length > size:
                st.truncated_at = pos
                return
            rec = _parse(op, f.read(length))
            pos += 9 + length
            yield rec, pos - 9 - length
            if isinstance(rec, Footer):
                st.complete = f.read(8) == MAGIC
                if not st.complete:
                    st.truncated_at = pos
                return


def _scan(path: Path, st: ScanState) -> Iterator[tuple[Channel, Message]]:
    """Every message of the file (chunks opened), the scan state filled in on the way."""
    for rec, start in _records(path, st):
        if not isinstance(rec, Chunk):
            out = _absorb(st, rec)
            if out is not None:
                yield out
            continue
        st.chunk_count += 1
        try:
            inner = breakup_chunk(rec, validate_crc=True)
        except Exception:  # noqa: BLE001 - a torn/corrupt chunk ends the usable data
            st.corrupt_chunks += 1
            st.truncated_at = start
            return
        for r in inner:
            out = _absorb(st, r)
            if out is not None:
                yield out


def _parse(op: int, body: bytes):
    reader = _READERS.get(op)
    if op == Opcode.MESSAGE:
        return Message.read(ReadDataStream(io.BytesIO(body)), len(body))
    if reader is None:
        return None  # attachments, indexes we do not use, unknown opcodes
    return reader(ReadDataStream(io.BytesIO(body)))


def _absorb(st: ScanState, rec) -> tuple[Channel, Message] | None:
    if isinstance(rec, Message):
        ch = st.channels.get(rec.channel_id)
        if ch is None:
            raise ValueError(f"message on unknown channel {rec.channel_id}")
        return ch, rec
    if isinstance(rec, Schema):
        st.schemas[rec.id] = rec
    elif isinstance(rec, Channel):
        st.channels[rec.id] = rec
    elif isinstance(rec, Metadata):
        st.metadata[rec.name] = dict(rec.metadata)
    elif isinstance(rec, Statistics):
        st.statistics = rec
    elif isinstance(rec, ChunkIndex):
        st.chunk_indexes.append(rec)
    elif isinstance(rec, MessageIndex):
        st.message_index_count += 1
    elif isinstance(rec, Header):
        st.header = rec
    return None


@dataclass
class TopicData:
    """All messages of one topic, sorted by log time (stable).

    ``times`` [ns] has shape (k,); ``raw`` holds the k CDR payloads.
    """

    name: str
    msg_type: str
    qos: list[QoS]
    times: np.ndarray
    raw: list[bytes]
    _decoded: list[Any] | None = None

    def __len__(self) -> int:
        return len(self.raw)

    @property
    def messages(self) -> list[Any]:
        """The decoded messages (rosbags dataclasses), decoded on first access."""
        if self._decoded is None:
            self._decoded = [deserialize(b, self.msg_type) for b in self.raw]
        return self._decoded

    def items(self) -> list[tuple[int, Any]]:
        """``[(log_time_ns, decoded message), ...]``."""
        return list(zip(self.times.tolist(), self.messages))


@dataclass
class JointStateArrays:
    """A JointState topic as arrays: k messages, n names.

    ``times`` [ns] (k,), int64 (log time = header stamp); ``position``,
    ``velocity``, ``effort`` (k, n) float64 in the units of the topic, or shape
    (k, 0) when the topic leaves that vector empty.
    """

    times: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass
class RunData:
    """A recorded run: per-topic data, MCAP metadata records and file status."""

    path: Path
    topics: dict[str, TopicData]
    metadata: dict[str, dict[str, str]]
    scan: ScanState

    @property
    def complete(self) -> bool:
        """True when the file was closed properly (summary and footer present)."""
        return self.scan.complete

    @property
    def scenario(self) -> dict[str, Any]:
        """The scenario parameters stored by :class:`McapRunWriter` (``{}`` if absent)."""
        rec = self.metadata.get("maglev_run", {})
        return json.loads(rec["scenario"]) if "scenario" in rec else {}

    @property
    def recording(self) -> dict[str, Any]:
        """What the run recorded (``topics``, ``every``, ``every_step``) when a recording plan
        limited it; ``{}``: every topic at every step.
        """
        rec = self.metadata.get("maglev_run", {})
        return json.loads(rec["recording"]) if "recording" in rec else {}

    @property
    def code_version(self) -> str | None:
        return self.metadata.get("maglev_run", {}).get("code_version")

    def __getitem__(self, topic: str) -> TopicData:
        try:
            return self.topics[topic]
        except KeyError:
            raise KeyError(
                f"topic {topic!r} not in {self.path} (has {sorted(self.topics)})"
            ) from None

    def joint_state(self, topic: str) -> JointStateArrays:
        """Arrays of a ``sensor_msgs/msg/JointState`` topic (see :class:`JointStateArrays`)."""
        td = self[topic]
        if td.msg_type != JOINT_STATE:
            raise ValueError(f"topic {topic} is {td.msg_type}, not {JOINT_STATE}")
        return joint_state_arrays(td.times, td.raw)


def summary_scan(path: str | os.PathLike) -> ScanState | None:
    """ScanState from a complete file's summary and metadata records, or None if it has none."""
    try:
        with open(path, "rb") as f:
            r = SeekingReader(f)
            summary = r.get_summary()
            if summary is None or summary.statistics is None:
                return None
            st = ScanState(
                header=r.get_header(),
                schemas=dict(summary.schemas),
                channels=dict(summary.channels),
                metadata={m.name: dict(m.metadata) for m in r.iter_metadata()},
                statistics=summary.statistics,
                chunk_indexes=list(summary.chunk_indexes),
                chunk_count=summary.statistics.chunk_count,
                complete=True,
            )
            st.message_index_count = sum(
                len(ci.message_index_offsets) for ci in summary.chunk_indexes
            )
            return st
    except Exception:  # noqa: BLE001 - bad footer/summary: the caller falls back to scanning
        return None


def run_metadata(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """The MCAP metadata records by name (``maglev_run``: the scenario, code version, ...):
    from a complete file's summary, else by scanning what a truncated file holds.
    """
    st = summary_scan(path)
    if st is None:
        st = ScanState()
        for _ in iter_messages(path, st, topics=()):
            pass
    return st.metadata


def read_run(path: str | os.PathLike, topics=None) -> RunData:
    """Read a recorded run (complete or truncated) into memory.

    Parameters
    ----------
    path
        The ``.mcap`` file.
    topics
        Optional topic names to keep (all by default).
    """
    st = ScanState()
    times: dict[int, list[int]] = {}
    raw: dict[int, list[bytes]] = {}
    for ch, msg in iter_messages(path, st, topics):
        times.setdefault(ch.id, []).append(msg.log_time)
        raw.setdefault(ch.id, []).append(bytes(msg.data))
    out: dict[str, TopicData] = {}
    for cid, ch in st.channels.items():
        if topics is not None and ch.topic not in topics:
            continue
        t = np.asarray(times.get(cid, []), dtype=np.int64)
        order = np.argsort(t, kind="stable")
        r = raw.get(cid, [])
        schema = st.schemas.get(ch.schema_id)
        out[ch.topic] = TopicData(
            name=ch.topic,
            msg_type=schema.name if schema else "",
            qos=channel_qos(ch),
            times=t[order],
            raw=[r[i] for i in order.tolist()],
        )
    return RunData(Path(path), out, st.metadata, st)


def channel_qos(ch: Channel) -> list[QoS]:
    """The offered QoS profiles stored in a channel's metadata (empty if none)."""
    text = ch.metadata.get("offered_qos_profiles", "")
    if not text:
        return []
    return [qos_from_rosbag2(d) for d in (yaml.safe_load(text) or [])]


# ---------------------------------------------------------------------- JointState fast path
def _align(p: int, a: int) -> int:
    """Align absolute offset p to a (CDR alignment counts from after the 4-byte encapsulation
    header).
    """
    r = (p - 4) % a
    return p if r == 0 else p + a - r


def _js_layout(b: bytes) -> tuple[list[str], list[tuple[int, int]]]:
    """Names and the (offset, count) of position/velocity/effort in one little-endian JointState
    CDR buffer.
    """
    if b[1] != 1:
        raise ValueError("only little-endian CDR is supported by the JointState fast path")
    p = 12  # encapsulation (4) + stamp sec/nanosec (8)
    (n,) = struct.unpack_from("<I", b, p)
    p += 4 + n  # frame_id (length includes the NUL)
    p = _align(p, 4)
    (count,) = struct.unpack_from("<I", b, p)
    p += 4
    names = []
    for _ in range(count):
        p = _align(p, 4)
        (n,) = struct.unpack_from("<I", b, p)
        names.append(b[p + 4 : p + 4 + n - 1].decode())
        p += 4 + n
    regions = []
    for _ in range(3):
        p = _align(p, 4)
        (k,) = struct.unpack_from("<I", b, p)
        p += 4
        if k:
            p = _align(p, 8)
        regions.append((p, k))
        p += 8 * k
    if p != len(b):
        raise ValueError(f"JointState CDR layout mismatch: parsed {p} bytes of {len(b)}")
    return names, regions


def _stack_same_layout(raw: list[bytes]):
    """(names, position, velocity, effort) of buffers that share one layout byte for byte
    (everything but stamps and numbers); None where they do not (then rosbags decodes them).
    """
    try:
        names, regions = _js_layout(raw[0])
    except (ValueError, struct.error):
        return None
    L = len(raw[0])
    if any(len(b) != L for b in raw):
        return None
    A = np.frombuffer(b"".join(raw), dtype=np.uint8).reshape(len(raw), L)
    fixed = np.ones(L, dtype=bool)
    fixed[4:12] = False  # the stamp varies per message
    for off, cnt in regions:
        fixed[off : off + 8 * cnt] = False
    if not (A[:, fixed] == A[0, fixed]).all():
        return None
    arrays = [
        np.ascontiguousarray(A[:, off : off + 8 * cnt])
        .view("<f8")
        .reshape(len(raw), cnt)
        .astype(np.float64)
        for off, cnt in regions
    ]
    # cross-check the byte-level parse against rosbags on one message
    m0 = deserialize(raw[0], JOINT_STATE)
    if list(m0.name) != names or not all(
        np.array_equal(getattr(m0, f), a[0])
        for f, a in zip(("position", "velocity", "effort"), arrays)
    ):
        return None
    return (names, *arrays)


def _stack_decoded(raw: list[bytes]):
    """(names, position, velocity, effort) through rosbags, message by message."""
    msgs = [deserialize(b, JOINT_STATE) for b in raw]
    names = list(msgs[0].name)
    if any(list(m.name) != names for m in msgs):
        raise ValueError("JointState names change within the topic: cannot stack into arrays")
    try:
        return (
            names,
            *(
                np.stack([np.asarray(getattr(m, f), dtype=np.float64) for m in msgs])
                for f in ("position", "velocity", "effort")
            ),
        )
    except ValueError as exc:
        raise ValueError(f"JointState vector lengths vary within the topic: {exc}") from None


def joint_state_arrays(times: np.ndarray, raw: list[bytes]) -> JointStateArrays:
    """Stack k JointState CDR buffers into arrays (vectorised when they share one layout)."""
    if not raw:
        z = np.zeros((0, 0))
        return JointStateArrays(np.zeros(0, np.int64), [], z, z.copy(), z.copy())
    names, pos, vel, eff = _stack_same_layout(raw) or _stack_decoded(raw)
    return JointStateArrays(np.asarray(times, dtype=np.int64), names, pos, vel, eff)
