"""McapWriterProcess: the run's MCAP written by a forked child, the same file as in-process;
errors reach the run; the file is completed even when the run's process is SIGKILLed.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import pytest
from mcap.reader import SeekingReader
from test_recording_writer import H_NS, write_run

from maglev_interfaces.msgs import CLOCK, JOINT_STATE, clock, serialize
from maglev_runtime.recording import McapRunWriter, read_run, writer_process
from maglev_runtime.recording.writer_process import McapWriterProcess, open_run_writer


def _summary(path):
    with open(path, "rb") as f:
        s = SeekingReader(f, validate_crcs=True).get_summary()
    channels = sorted(
        (c.topic, c.message_encoding, tuple(sorted(c.metadata.items())))
        for c in s.channels.values()
    )
    schemas = sorted((sc.name, sc.encoding, sc.data) for sc in s.schemas.values())
    return channels, schemas, s.statistics.message_count, dict(s.statistics.channel_message_counts)


@pytest.mark.parametrize("ring_bytes", [None, 4096])
def test_same_file_content_as_the_in_process_writer(tmp_path, monkeypatch, ring_bytes):
    """Same calls, same bag: every message's bytes and times, channels with their QoS and type
    hash, schemas, statistics (wall-clock fields of the metadata aside).  With a 4 KiB ring the
    frames wrap around it ~100 times, the run waits for the child's credits, and the JointState
    frames (more than a quarter of the ring) go through the pipe, between the ring's frames.
    """
    if ring_bytes is not None:
        monkeypatch.setattr(writer_process, "RING_BYTES", ring_bytes)
    a, b = tmp_path / "a" / "run.mcap", tmp_path / "b" / "run.mcap"
    for p, cls in ((a, McapRunWriter), (b, McapWriterProcess)):
        write_run(p, 700, writer=cls, compression="zstd", max_chunk_age_s=None, metadata_yaml=True)
    ra, rb = read_run(a), read_run(b)
    assert rb.complete and sorted(ra.topics) == sorted(rb.topics) == [
        "/air_gaps",
        "/clock",
        "/diagnostics",
    ]
    for t in ra.topics:
        assert ra[t].raw == rb[t].raw and list(ra[t].times) == list(rb[t].times), t
    assert _summary(a) == _summary(b)
    assert _summary(b)[2] == 700 * 2 + 70
    assert ra.metadata["maglev_run"]["scenario"] == rb.metadata["maglev_run"]["scenario"]
    assert (b.parent / "metadata.yaml").read_text().count("message_count: 700") == 2


def test_bad_input_is_refused_before_any_child_starts(tmp_path):
    p = tmp_path / "run.mcap"
    p.write_bytes(b"")
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        McapWriterProcess(p)
    with pytest.raises(ValueError, match="chunk_size must be >= 1024"):
        McapWriterProcess(tmp_path / "x.mcap", chunk_size=10)
    with pytest.raises(ValueError, match="compression must be one of"):
        McapWriterProcess(tmp_path / "y.mcap", compression="gzip")
    with McapWriterProcess(tmp_path / "z.mcap") as w:
        w.add_topic("/clock", CLOCK)
        assert w.has_topic("/clock") and not w.has_topic("/other")
        with pytest.raises(ValueError, match="/clock is recorded as rosgraph_msgs/msg/Clock"):
            w.write("/clock", JOINT_STATE, b"\0\1\0\0", 0)
    with pytest.raises(RuntimeError, match="is closed"):
        w.write("/clock", CLOCK, serialize(clock(0), CLOCK), 0)


def test_a_failure_in_the_child_is_raised_in_the_run(tmp_path):
    w = McapWriterProcess(tmp_path / "run.mcap")
    w.write("/clock", CLOCK, serialize(clock(0), CLOCK), "not a time")  # fails in the child
    with pytest.raises(RuntimeError, match=r"failed \(exit code 1\): ValueError: invalid literal"):
        for _ in range(200_000):  # until the pipe breaks, or at close
            w.write("/clock", CLOCK, serialize(clock(0), CLOCK), 0)
        w.close()
    assert w.closed


def test_two_writers_in_one_process_close_independently(tmp_path):
    """A second writer's child must not hold the first one's pipe (close() would wait forever)."""
    a = McapWriterProcess(tmp_path / "a.mcap")
    b = McapWriterProcess(tmp_path / "b.mcap")
    a.write("/clock", CLOCK, serialize(clock(0), CLOCK), 0)
    t0 = time.monotonic()
    done = threading.Event()
    threading.Thread(target=lambda: (a.close(), done.set()), daemon=True).start()
    assert done.wait(20.0), "closing the first writer hung"
    assert time.monotonic() - t0 < 20.0 and read_run(tmp_path / "a.mcap").complete
    b.close()
    assert read_run(tmp_path / "b.mcap").complete


def test_the_child_ignores_a_ctrl_c_and_finishes_in_order(tmp_path):
    w = McapWriterProcess(tmp_path / "run.mcap")
    os.kill(w.pid, signal.SIGINT)
    os.kill(w.pid, signal.SIGTERM)
    for k in range(50):
        w.write("/clock", CLOCK, serialize(clock(k * H_NS), CLOCK), k * H_NS)
    w.close()
    run = read_run(tmp_path / "run.mcap")
    assert run.complete and len(run["/clock"]) == 50


def test_open_run_writer_forks_only_without_other_threads(tmp_path, monkeypatch):
    monkeypatch.setattr(threading, "active_count", lambda: 1)  # pytest-xdist runs threads
    w = open_run_writer(tmp_path / "a.mcap")
    assert isinstance(w, McapWriterProcess)
    w.close()
    monkeypatch.undo()
    stop = threading.Event()
    t = threading.Thread(target=stop.wait, daemon=True)
    t.start()
    try:
        w = open_run_writer(tmp_path / "b.mcap")
        assert type(w) is McapRunWriter
        w.close()
    finally:
        stop.set()
    assert type(open_run_writer(tmp_path / "c.mcap", process=False)) is McapRunWriter


RUN = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from maglev_interfaces.msgs import CLOCK, JOINT_STATE, clock, joint_state, serialize
    from maglev_runtime.recording.writer_process import McapWriterProcess

    names = [f"s0_m{m:02d}_h{h}" for m in range(24) for h in range(2)]
    w = McapWriterProcess(sys.argv[1], {"steps": 3000}, max_chunk_age_s=None)
    for k in range(3000):
        t = k * 1_000_000
        w.write_many([
            ("/clock", CLOCK, serialize(clock(t), CLOCK), t, None),
            ("/air_gaps", JOINT_STATE,
             serialize(joint_state(t, names, np.full(48, float(k))), JOINT_STATE), t, None),
        ])
    print(w.pid, flush=True)
    time.sleep(60)  # SIGKILLed here, the writer never closed
    """
)


def test_sigkill_of_the_run_loses_nothing_it_sent(tmp_path):
    """The in-process writer loses the open chunk on SIGKILL; with the child, the run's death
    is the pipe's end: the child writes everything sent and closes the file with its summary.
    """
    p = tmp_path / "run.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", RUN, str(p)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    assert line.strip(), proc.stderr.read()
    child = int(line)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and os.path.exists(f"/proc/{child}"):
        time.sleep(0.02)
    run = read_run(p)
    assert run.complete
    assert len(run["/clock"]) == len(run["/air_gaps"]) == 3000
    assert _summary(p)[2] == 6000


def test_a_run_that_dies_after_its_bell_loses_nothing(tmp_path):
    """The child's side alone: the run rang the bell and died before reading the credit (the
    credit pipe is broken): the child still writes every frame, those after the bell (read from
    the ring's header at the pipe's end) included.
    """
    import pickle

    ring = writer_process._Ring(1 << 16)
    calls_r, calls_w = os.pipe()
    credits_r, credits_w = os.pipe()
    os.close(credits_r)  # the run is gone: a credit is a broken pipe
    head = 0
    for k in range(40):
        t = k * H_NS
        frame = ("write_many", ([("/clock", CLOCK, serialize(clock(t), CLOCK), t, None)],))
        head = ring.put(head, pickle.dumps(frame))
        if k == 24:
            os.write(calls_w, writer_process._BELL + writer_process._U64.pack(head))
    os.close(calls_w)
    p = tmp_path / "run.mcap"
    w = McapRunWriter(p)
    writer_process._serve_calls(ring, calls_r, credits_w, w)
    w.close()
    assert [t for t in read_run(p)["/clock"].times] == [k * H_NS for k in range(40)]


def test_an_inline_frame_split_across_pipe_reads_is_read_whole(tmp_path):
    """A frame too big for the ring comes through the pipe and may arrive in pieces, even
    inside its 5-byte header (the review's case): the child waits for the rest.
    """
    import pickle

    ring = writer_process._Ring(1 << 16)
    calls_r, calls_w = os.pipe()
    credits_r, credits_w = os.pipe()
    frame = ("write_many", ([("/clock", CLOCK, serialize(clock(H_NS), CLOCK), H_NS, None)],))
    body = pickle.dumps(frame)
    msg = writer_process._INLINE + writer_process._U32.pack(len(body)) + body

    def send_in_pieces():
        for piece in (msg[:3], msg[3:7], msg[7:]):
            os.write(calls_w, piece)
            time.sleep(0.05)
        os.close(calls_w)

    t = threading.Thread(target=send_in_pieces)
    t.start()
    p = tmp_path / "run.mcap"
    w = McapRunWriter(p)
    writer_process._serve_calls(ring, calls_r, credits_w, w)
    t.join()
    w.close()
    for fd in (calls_r, credits_r, credits_w):
        os.close(fd)
    assert list(read_run(p)["/clock"].times) == [H_NS]


def test_frames_reach_the_file_within_the_chunk_age_without_a_flush(tmp_path):
    """Bells go out by volume (an eighth of the ring) and at least every half chunk age: a
    slow run's steps reach the file as soon as with the in-process writer.
    """
    p = tmp_path / "run.mcap"
    w = McapWriterProcess(p, max_chunk_age_s=0.1)
    try:
        for k in range(40):  # ~4 s of a slow run in 2 s
            w.write("/clock", CLOCK, serialize(clock(k * H_NS), CLOCK), k * H_NS)
            time.sleep(0.05)
        time.sleep(0.3)
        seen = len(read_run(p)["/clock"])  # the file as it is on disk, still open
    finally:
        w.close()
    assert seen >= 30, seen
