"""MCAP recording of runs (rosbag2-compatible), reading back, replay.

* :class:`McapRunWriter` - raw mcap writer with ros2 profile, schemas, QoS, statistics;
* :class:`McapWriterProcess` - the same writer in a forked child process (a run's bag);
* :class:`Recorder` - subscribes over a Bus and records with log time = sim time;
* :func:`read_run` - reads complete or truncated files into :class:`RunData`;
* :func:`play` - replays onto a Bus with ``/clock``.
"""

from maglev_runtime.recording.mcap_writer import (
    McapRunWriter,
    RunWriter,
    install_close_on_signals,
)
from maglev_runtime.recording.player import PlayStats, play
from maglev_runtime.recording.reader import JointStateArrays, RunData, TopicData, read_run
from maglev_runtime.recording.recorder import Recorder
from maglev_runtime.recording.writer_process import McapWriterProcess

__all__ = [
    "McapRunWriter",
    "McapWriterProcess",
    "RunWriter",
    "install_close_on_signals",
    "Recorder",
    "read_run",
    "RunData",
    "TopicData",
    "JointStateArrays",
    "play",
    "PlayStats",
]
