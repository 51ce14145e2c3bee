"""ROS 2 Jazzy message types, CDR and type hashes, from rosbags (no ROS install).

Only common_interfaces types are used on the bus.  Helpers here convert between
numpy arrays and the messages the nodes exchange.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

JOINT_STATE = "sensor_msgs/msg/JointState"
CLOCK = "rosgraph_msgs/msg/Clock"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"


def msg_class(msg_type: str):
    """The rosbags dataclass of a ROS 2 type name like ``sensor_msgs/msg/JointState``."""
    return TYPESTORE.types[msg_type]


def serialize(msg: Any, msg_type: str) -> bytes:
    """CDR (XCDR1, little endian, with the 4-byte encapsulation header)."""
    return bytes(TYPESTORE.serialize_cdr(msg, msg_type))


def deserialize(data: bytes, msg_type: str) -> Any:
    return TYPESTORE.deserialize_cdr(data, msg_type)


@lru_cache(maxsize=None)
def rihs01(msg_type: str) -> str:
    """RIHS01 type hash, e.g. ``RIHS01_692f...`` for rosgraph_msgs/msg/Clock."""
    return TYPESTORE.hash_rihs01(msg_type)


@lru_cache(maxsize=None)
def msgdef(msg_type: str) -> str:
    """The ``ros2msg`` schema text (root .msg, then its dependencies) for MCAP."""
    text, _ = TYPESTORE.generate_msgdef(msg_type, ros_version=2)
    return text


def stamp(t_ns: int):
    """builtin_interfaces/Time from integer nanoseconds."""
    Time = msg_class("builtin_interfaces/msg/Time")
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def stamp_ns(t) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def joint_state(t_ns: int, names: list[str], position=None, velocity=None, effort=None, frame_id: str = ""):
    """sensor_msgs/JointState from numpy vectors (any of them may be omitted)."""
    JS = msg_class(JOINT_STATE)
    Header = msg_class("std_msgs/msg/Header")
    empty = np.zeros(0, dtype=np.float64)

    def arr(a):
        return empty if a is None else np.ascontiguousarray(a, dtype=np.float64)

    return JS(
        header=Header(stamp=stamp(t_ns), frame_id=frame_id),
        name=list(names),
        position=arr(position),
        velocity=arr(velocity),
        effort=arr(effort),
    )


def clock(t_ns: int):
    return msg_class(CLOCK)(clock=stamp(t_ns))
