"""rosbag2-compatible MCAP writer for recorded runs.

What ``ros2 bag play`` (Jazzy, ``rosbag2_storage_mcap``) needs and what this
writer therefore produces:

* profile ``ros2``; per message type a schema named ``pkg/msg/Type`` with
  encoding ``ros2msg`` (rosbags' ``generate_msgdef`` text); per topic a channel
  with message encoding ``cdr`` and channel metadata ``offered_qos_profiles``
  (the YAML sequence rosbag2's ``serialize_rclcpp_qos_vector`` writes, metadata
  version 9 enum spellings) and ``topic_type_hash`` (RIHS01);
* chunks with message indexes, chunk indexes, a Statistics record and summary
  offsets (the mcap ``Writer`` builds them; the reader tests verify it);
* a metadata record ``rosbag2`` whose ``serialized_metadata`` is the YAML of
  rosbag2's ``BagMetadata`` (version 9), written at close, and a metadata
  record ``maglev_run`` with the scenario parameters (JSON), the code version
  and the start wall time, written first so that a killed run keeps it.

Log time is sim time in integer nanoseconds.  Robustness: the output stream is
flushed to the OS after every finished chunk, so a SIGKILL loses at most the
open chunk (``max_chunk_age_s`` bounds that in wall time as well); the writer
is a context manager, and :func:`install_close_on_signals` closes it on
SIGINT/SIGTERM before chaining to the previous handler.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import io
import json
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any, Callable

import numpy as np
import yaml
from mcap.writer import CompressionType, IndexType, Writer

from maglev_interfaces.msgs import CLOCK, msgdef, rihs01
from maglev_runtime.bus.base import QOS_CLOCK, QOS_LOCKSTEP, QoS

#: metadata record with our run description
RUN_METADATA_NAME = "maglev_run"
#: rosbag2 metadata record name and the BagMetadata version written into it
ROSBAG2_METADATA_NAME = "rosbag2"
ROSBAG2_METADATA_VERSION = 9
#: rmw's RMW_DURATION_INFINITE {sec, nsec}: what rclcpp reports for "no deadline/lifespan/lease"
_INFINITE = {"sec": 9223372036, "nsec": 854775807}

_COMPRESSION = {
    "none": CompressionType.NONE,
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
}


def qos_to_rosbag2(qos: QoS) -> dict[str, Any]:
    """One offered QoS profile in rosbag2's YAML form (metadata version 9 spellings).

    Keys and order follow ``YAML::convert<Rosbag2QoS>::encode`` in
    ``rosbag2_storage/qos.cpp``; enum values use ``rmw_qos_*_policy_to_str``.
    ``keep_all`` profiles report depth 0, as rmw does.
    """
    return {
        "history": qos.history,
        "depth": int(qos.depth) if qos.history == "keep_last" else 0,
        "reliability": qos.reliability,
        "durability": qos.durability,
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


def qos_from_rosbag2(d: dict[str, Any]) -> QoS:
    """Inverse of :func:`qos_to_rosbag2`; also accepts the integer enums of metadata v8."""
    rel = {1: "reliable", 2: "best_effort"}
    dur = {1: "transient_local", 2: "volatile"}
    hist = {1: "keep_last", 2: "keep_all"}

    def pick(v, table, default):
        if isinstance(v, int):
            return table.get(v, default)
        v = str(v).lower()
        return v if v in table.values() else default

    return QoS(
        reliability=pick(d.get("reliability"), rel, "reliable"),
        durability=pick(d.get("durability"), dur, "volatile"),
        history=pick(d.get("history"), hist, "keep_last"),
        depth=max(0, int(d.get("depth", 0) or 0)),
    )


def dump_qos_profiles(profiles: list[QoS]) -> str:
    """The ``offered_qos_profiles`` channel metadata string (a YAML block sequence)."""
    return yaml.safe_dump(
        [qos_to_rosbag2(q) for q in profiles], sort_keys=False, default_flow_style=False
    ).strip()


def default_qos(topic: str, msg_type: str) -> QoS:
    """The QoS our publishers offer when the caller does not say: /clock best effort, else
    lock-step.
    """
    return QOS_CLOCK if (topic == "/clock" or msg_type == CLOCK) else QOS_LOCKSTEP


def code_version() -> str:
    """``git describe --always --dirty --tags`` of the source tree, else the package version."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "describe", "--always", "--dirty", "--tags"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        )
        if out.stdout.strip():
            return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        return "maglev_runtime " + version("maglev_runtime")
    except Exception:  # noqa: BLE001 - any metadata failure just means "unknown"
        return "unknown"


class _FlushingStream:
    """A write-through wrapper: every write the mcap Writer issues reaches the OS at once.

    The Writer only writes whole records (header, metadata, finished chunks and
    their message indexes, the summary), so per-message cost is unaffected and
    a SIGKILL can only lose the chunk still being built in memory.  Not a
    ``RawIOBase`` on purpose: the Writer would wrap that in a buffer.
    """

    def __init__(self, f: io.BufferedWriter) -> None:
        self._f = f

    def write(self, data) -> int:
        n = self._f.write(data)
        self._f.flush()
        return n

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


@dataclass
class _Topic:
    channel_id: int
    msg_type: str
    qos: QoS
    count: int = 0


@dataclass
class WriterStats:
    """Counters of a finished or running writer (times in sim ns)."""

    message_count: int = 0
    start_ns: int | None = None
    end_ns: int | None = None
    per_topic: dict[str, int] = field(default_factory=dict)


def check_options(chunk_size: int, compression: str, max_chunk_age_s: float | None) -> None:
    """Raise ``ValueError`` naming the first writer option out of its range."""
    if chunk_size < 1024:
        raise ValueError(f"chunk_size must be >= 1024 bytes, got {chunk_size}")
    if compression not in _COMPRESSION:
        raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}, got {compression!r}")
    if max_chunk_age_s is not None and not max_chunk_age_s > 0:
        raise ValueError(f"max_chunk_age_s must be > 0 or None, got {max_chunk_age_s}")


def claim_output(path: Path, overwrite: bool, metadata_yaml: bool) -> io.BufferedWriter:
    """Create ``path`` (and its directory) for writing; ``FileExistsError`` if it, or the
    ``metadata.yaml`` beside it when one will be written, exists and ``overwrite`` is false.
    """
    if not overwrite:
        for p in (path, path.parent / "metadata.yaml" if metadata_yaml else None):
            if p is not None and p.exists():
                raise FileExistsError(
                    f"refusing to overwrite existing {p} (pass overwrite=True to replace it)"
                )
    path.parent.mkdir(parents=True, exist_ok=True)
    # 'xb' makes the no-overwrite check race free
    return open(path, "wb" if overwrite else "xb")


class RunWriter:
    """What records a run (the recorders' interface): :class:`McapRunWriter` in this process,
    ``writer_process.McapWriterProcess`` in a child.  Subclasses implement ``add_topic``,
    ``has_topic``, ``write_many``, ``add_block``, ``write_block``, ``flush``, ``close`` and
    ``closed``.
    """

    def write(
        self,
        topic: str,
        msg_type: str,
        cdr: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one CDR message (encapsulation header included) at sim time ``log_time_ns``."""
        self.write_many(((topic, msg_type, cdr, log_time_ns, publish_time_ns),))

    def write_many(self, items) -> None:  # pragma: no cover - the subclasses' own
        raise NotImplementedError

    def add_block(self, block_id: int, entries: tuple[tuple[str, str, int, int], ...]) -> None:
        """Name a block layout (see :meth:`write_block`): ``entries`` ``(topic, msg_type, start,
        size)``, each a registered topic's message at ``blob[start:start + size]``.
        """
        raise NotImplementedError  # pragma: no cover - the subclasses' own

    def write_block(self, block_id: int, blob: bytes, log_time_ns: int, more=()) -> None:
        """Append the messages that layout ``block_id`` places in ``blob``, all at
        ``log_time_ns``, then the items ``more`` (as for :meth:`write_many`): what
        :meth:`write_many` of the messages cut out of ``blob`` writes, in one piece for a
        whole step.
        """
        raise NotImplementedError  # pragma: no cover - the subclasses' own

    def close(self) -> None:  # pragma: no cover - the subclasses' own
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class McapRunWriter(RunWriter):
    """Write one run to a rosbag2-compatible MCAP file.

    Parameters
    ----------
    path
        Output file (``.mcap``).  Never overwritten unless ``overwrite=True``.
    metadata
        The scenario: every parameter of the run (JSON-serialisable).  Stored
        as JSON text in the ``maglev_run`` metadata record under ``scenario``.
    chunk_size
        Chunk size [bytes] at which a chunk is finished and flushed.
    compression
        ``"none"`` (rosbag2's default), ``"zstd"`` or ``"lz4"`` chunk compression.
    max_chunk_age_s
        Wall-clock bound [s] on how long a chunk stays open; ``None`` disables.
    overwrite
        Replace an existing file.
    metadata_yaml
        Also write rosbag2's ``metadata.yaml`` next to the file at close, making
        the directory a rosbag2 bag (``ros2 bag play DIR``).
    recording
        What was recorded when not everything at every step (topics, decimation): stored as
        JSON in the ``maglev_run`` record under ``recording``.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: dict[str, Any] | None = None,
        chunk_size: int = 1 << 20,
        compression: str = "none",
        max_chunk_age_s: float | None = 1.0,
        overwrite: bool = False,
        metadata_yaml: bool = False,
        recording: dict[str, Any] | None = None,
    ) -> None:
        check_options(chunk_size, compression, max_chunk_age_s)
        self.path = Path(path)
        self._metadata_yaml_path = self.path.parent / "metadata.yaml" if metadata_yaml else None
        self._file = claim_output(self.path, overwrite, metadata_yaml)
        self._stream = _FlushingStream(self._file)
        self._writer = Writer(
            self._stream,
            chunk_size=chunk_size,
            compression=_COMPRESSION[compression],
            index_types=IndexType.ALL,
            repeat_channels=True,
            repeat_schemas=True,
            use_chunking=True,
            use_statistics=True,
            use_summary_offsets=True,
            enable_crcs=True,
        )
        self._writer.start(profile="ros2", library="maglev_runtime.recording (mcap-python)")
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._blocks: dict[int, tuple[tuple[str, str, int, int], ...]] = {}
        self._max_age = max_chunk_age_s
        self._chunk_opened_at: float | None = None
        self._lock = threading.RLock()
        self._closed = False
        self._busy = 0  # > 0 while the mcap Writer's state is being changed
        self._pending_signal: tuple[int, Any, Callable] | None = None
        self.stats = WriterStats()
        self.start_wall_time_ns = time.time_ns()
        self.code_version = code_version()
        self.run_metadata = self._run_record(metadata or {})
        if recording is not None:
            self.run_metadata["recording"] = json.dumps(recording, sort_keys=True)
        self._writer.add_metadata(RUN_METADATA_NAME, self.run_metadata)

    # ------------------------------------------------------------------ setup
    def _run_record(self, metadata: dict[str, Any]) -> dict[str, str]:
        wall = _dt.datetime.fromtimestamp(self.start_wall_time_ns / 1e9, tz=_dt.timezone.utc)
        return {
            "scenario": json.dumps(metadata, sort_keys=True, default=_json_default),
            "code_version": self.code_version,
            "start_wall_time": wall.isoformat(),
            "start_wall_time_ns": str(self.start_wall_time_ns),
            "time_base": "log_time = sim time [ns]",
            "writer": "maglev_runtime.recording.McapRunWriter",
        }

    def add_topic(self, topic: str, msg_type: str, qos: QoS | None = None) -> int:
        """Register a topic (schema + channel) before its first message; returns the channel id.

        Idempotent for the same type; a different type on a known topic raises ``ValueError``.
        """
        with self._lock:
            self._check_open()
            known = self._topics.get(topic)
            if known is not None:
                if known.msg_type != msg_type:
                    raise ValueError(
                        f"topic {topic} is recorded as {known.msg_type}, got {msg_type}"
                    )
                return known.channel_id
            qos = qos or default_qos(topic, msg_type)
            schema_id = self._schemas.get(msg_type)
            if schema_id is None:
                schema_id = self._writer.register_schema(
                    name=msg_type, encoding="ros2msg", data=msgdef(msg_type).encode()
                )
                self._schemas[msg_type] = schema_id
            channel_id = self._writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=schema_id,
                metadata={
                    "offered_qos_profiles": dump_qos_profiles([qos]),
                    "topic_type_hash": rihs01(msg_type),
                },
            )
            self._topics[topic] = _Topic(channel_id, msg_type, qos)
            self.stats.per_topic[topic] = 0
            return channel_id

    def has_topic(self, topic: str) -> bool:
        """True once ``topic`` has a channel in the file."""
        return topic in self._topics

    def add_block(self, block_id: int, entries: tuple[tuple[str, str, int, int], ...]) -> None:
        """Name a block layout (see :meth:`RunWriter.add_block`); ``ValueError`` for a topic that
        is not registered with that type.
        """
        with self._lock:
            self._check_open()
            for topic, msg_type, _start, _size in entries:
                t = self._topics.get(topic)
                if t is None or t.msg_type != msg_type:
                    raise ValueError(
                        f"block {block_id}: topic {topic} is not registered as {msg_type}"
                    )
            self._blocks[block_id] = tuple(entries)

    def write_block(self, block_id: int, blob: bytes, log_time_ns: int, more=()) -> None:
        """See :meth:`RunWriter.write_block`; ``ValueError`` for a block without a layout."""
        entries = self._blocks.get(block_id)
        if entries is None:
            raise ValueError(f"block {block_id} has no layout (add_block first)")
        t = int(log_time_ns)
        items = [(tp, mt, blob[s : s + n], t, None) for tp, mt, s, n in entries]
        items += more
        self.write_many(items)

    # ------------------------------------------------------------------ hot path
    def write_many(self, items) -> None:
        """Append messages ``(topic, msg_type, cdr, log_time_ns, publish_time_ns or None)`` in
        order.

        One lock and one signal deferral for the batch (the lock-step recorder writes a whole step
        at once); each message is written exactly as by :meth:`write`.
        """
        with self._lock:
            self._busy += 1
            try:
                self._check_open()
                st = self.stats
                add = self._writer.add_message
                for topic, msg_type, cdr, log_time_ns, publish_time_ns in items:
                    t = self._topics.get(topic)
                    if t is None or t.msg_type != msg_type:
                        self.add_topic(topic, msg_type)
                        t = self._topics[topic]
                    t.count += 1
                    log_time_ns = int(log_time_ns)
                    add(
                        channel_id=t.channel_id,
                        log_time=log_time_ns,
                        data=cdr,
                        publish_time=log_time_ns
                        if publish_time_ns is None
                        else int(publish_time_ns),
                        sequence=t.count & 0xFFFFFFFF,
                    )
                    st.message_count += 1
                    st.per_topic[topic] = t.count
                    if st.start_ns is None or log_time_ns < st.start_ns:
                        st.start_ns = log_time_ns
                    if st.end_ns is None or log_time_ns > st.end_ns:
                        st.end_ns = log_time_ns
                if self._max_age is not None:
                    now = time.monotonic()
                    if self._chunk_opened_at is None:
                        self._chunk_opened_at = now
                    elif now - self._chunk_opened_at > self._max_age:
                        self._writer.flush()  # finishes the open chunk
                        self._chunk_opened_at = None
            finally:
                self._busy -= 1
        self._run_pending_signal()

    def _run_pending_signal(self) -> None:
        """Act on a signal that arrived while the Writer's state was mid-update."""
        if self._busy or self._pending_signal is None:
            return
        signum, frame, chain = self._pending_signal
        self._pending_signal = None
        self.close()
        chain(signum, frame)

    def flush(self) -> None:
        """Finish the open chunk and push everything to the OS."""
        with self._lock:
            self._check_open()
            self._writer.flush()
            self._chunk_opened_at = None

    # ------------------------------------------------------------------ closing
    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Write the rosbag2 metadata, the summary and the footer; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._busy += 1
            try:
                rosbag2 = self.rosbag2_metadata()
                self._writer.add_metadata(
                    ROSBAG2_METADATA_NAME,
                    {
                        "serialized_metadata": yaml.safe_dump(
                            rosbag2, sort_keys=False, default_flow_style=False
                        )
                    },
                )
                self._writer.finish()
                self._stream.close()
                if self._metadata_yaml_path is not None:
                    tmp = self._metadata_yaml_path.with_suffix(".yaml.tmp")
                    tmp.write_text(
                        yaml.safe_dump(
                            {"rosbag2_bagfile_information": rosbag2},
                            sort_keys=False,
                            default_flow_style=False,
                        )
                    )
                    tmp.replace(self._metadata_yaml_path)
            finally:
                if not self._file.closed:
                    self._file.close()
                self._busy -= 1
        self._run_pending_signal()

    def rosbag2_metadata(self) -> dict[str, Any]:
        """rosbag2 ``BagMetadata`` (version 9) as a dict, keys in ``YAML::convert<BagMetadata>``
        order.
        """
        st = self.stats
        start = st.start_ns or 0
        duration = (st.end_ns - st.start_ns) if st.message_count else 0
        topics = [
            {
                "topic_metadata": {
                    "name": name,
                    "type": t.msg_type,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [qos_to_rosbag2(t.qos)],
                    "type_description_hash": rihs01(t.msg_type),
                },
                "message_count": t.count,
            }
            for name, t in self._topics.items()
        ]
        return {
            "version": ROSBAG2_METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": int(duration)},
            "starting_time": {"nanoseconds_since_epoch": int(start)},
            "message_count": st.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.path.name],
            "files": [
                {
                    "path": self.path.name,
                    "starting_time": {"nanoseconds_since_epoch": int(start)},
                    "duration": {"nanoseconds": int(duration)},
                    "message_count": st.message_count,
                }
            ],
            "custom_data": {
                "maglev.code_version": self.code_version,
                "maglev.start_wall_time": self.run_metadata["start_wall_time"],
            },
            "ros_distro": "jazzy",
        }

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"MCAP writer for {self.path} is closed")

    def __del__(self) -> None:  # last resort, e.g. an owner that forgot close()
        try:
            if not self._closed:
                self.close()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass


def _json_default(o: Any) -> Any:
    """JSON for numpy scalars/arrays, paths and dataclasses in scenario parameters."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, os.PathLike):
        return os.fspath(o)
    if dataclasses.is_dataclass(o) and not isinstance(o, type):
        return dataclasses.asdict(o)
    raise TypeError(f"scenario metadata value of type {type(o).__name__} is not JSON serialisable")


def install_close_on_signals(
    writer: McapRunWriter, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)
) -> Callable[[], None]:
    """Close ``writer`` on SIGINT/SIGTERM, then chain to the handler that was installed before.

    Chaining: a callable previous handler is called (Python's default SIGINT
    handler raises ``KeyboardInterrupt``); ``SIG_DFL`` is restored and the
    signal re-raised, so the process still dies of it; ``SIG_IGN`` means the
    signal is otherwise ignored.  If the signal lands while the writer is inside
    :meth:`McapRunWriter.write` or ``close``, acting on it is deferred to the end of that call.
    Must be called from the main thread.  Returns a function that restores the
    previous handlers.
    """
    previous: dict[int, Any] = {}

    def chain(signum: int, frame: Any) -> None:
        prev = previous.get(signum, signal.SIG_DFL)
        if callable(prev):
            prev(signum, frame)
        elif prev == signal.SIG_DFL:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)

    def handler(signum: int, frame: Any) -> None:
        if writer._busy:
            writer._pending_signal = (signum, frame, chain)
            return
        writer.close()
        chain(signum, frame)

    for s in signals:
        previous[s] = signal.getsignal(s)
        signal.signal(s, handler)

    def restore() -> None:
        for s, h in previous.items():
            if signal.getsignal(s) is handler:
                signal.signal(s, h if h is not None else signal.SIG_DFL)

    return restore
