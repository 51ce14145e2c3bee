"""ROS 2 Jazzy message types, CDR and type hashes, from rosbags (no ROS install).

Only common_interfaces types are used on the bus.  Helpers here convert between
numpy arrays and the messages the nodes exchange.
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_typestore


@lru_cache(maxsize=1)
def typestore():
    """The ROS 2 Jazzy type store of rosbags, built at first use: building it costs ~70 ms, which a
    run that never touches a message (``maglev run --mode direct``) does not pay.
    """
    return get_typestore(Stores.ROS2_JAZZY)


JOINT_STATE = "sensor_msgs/msg/JointState"
CLOCK = "rosgraph_msgs/msg/Clock"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"


def msg_class(msg_type: str):
    """The rosbags dataclass of a ROS 2 type name like ``sensor_msgs/msg/JointState``."""
    return typestore().types[msg_type]


def serialize(msg: Any, msg_type: str) -> bytes:
    """CDR (XCDR1, little endian, with the 4-byte encapsulation header)."""
    return bytes(typestore().serialize_cdr(msg, msg_type))


def deserialize(data: bytes, msg_type: str) -> Any:
    return typestore().deserialize_cdr(data, msg_type)


@lru_cache(maxsize=None)
def rihs01(msg_type: str) -> str:
    """RIHS01 type hash, e.g. ``RIHS01_692f...`` for rosgraph_msgs/msg/Clock."""
    return typestore().hash_rihs01(msg_type)


@lru_cache(maxsize=None)
def msgdef(msg_type: str) -> str:
    """The ``ros2msg`` schema text (root .msg, then its dependencies) for MCAP."""
    text, _ = typestore().generate_msgdef(msg_type, ros_version=2)
    return text


def stamp(t_ns: int):
    """builtin_interfaces/Time from integer nanoseconds."""
    Time = msg_class("builtin_interfaces/msg/Time")
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def stamp_ns(t) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def joint_state(
    t_ns: int, names: list[str], position=None, velocity=None, effort=None, frame_id: str = ""
):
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


# --------------------------------------------------------------- lock-step control messages
# The lock step sends a Clock (grants, /clock) and a Header (acknowledgements) every step; these
# two layouts are short enough to pack directly.  tests/bus checks them byte for byte against
# rosbags' serializer and deserializer.
_CDR_LE = b"\x00\x01\x00\x00"
_TIME_LE, _TIME_BE = struct.Struct("<iI"), struct.Struct(">iI")
_U32_LE, _U32_BE = struct.Struct("<I"), struct.Struct(">I")


def clock_cdr(t_ns: int) -> bytes:
    """CDR of rosgraph_msgs/Clock at ``t_ns`` (= ``serialize(clock(t_ns), CLOCK)``)."""
    t_ns = int(t_ns)
    return _CDR_LE + _TIME_LE.pack(t_ns // 1_000_000_000, t_ns % 1_000_000_000)


def header_cdr(t_ns: int, frame_id: str) -> bytes:
    """CDR of std_msgs/Header (stamp ``t_ns``, ``frame_id``)."""
    t_ns = int(t_ns)
    f = frame_id.encode() + b"\0"
    return (
        _CDR_LE
        + _TIME_LE.pack(t_ns // 1_000_000_000, t_ns % 1_000_000_000)
        + _U32_LE.pack(len(f))
        + f
    )


def _time_of(data: bytes) -> tuple[int, struct.Struct]:
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError(f"not a CDR message with a leading stamp ({len(data)} bytes)")
    big = data[1] == 0
    sec, nsec = (_TIME_BE if big else _TIME_LE).unpack_from(data, 4)
    if nsec >= 1_000_000_000:
        raise ValueError(f"nanosec {nsec} out of range [0, 1e9)")
    return sec * 1_000_000_000 + nsec, (_U32_BE if big else _U32_LE)


def clock_stamp_ns(data: bytes) -> int:
    """Stamp [ns] of a rosgraph_msgs/Clock CDR message; ValueError if malformed."""
    return _time_of(data)[0]


def header_from_cdr(data: bytes) -> tuple[int, str]:
    """(stamp [ns], frame_id) of a std_msgs/Header CDR message; ValueError if malformed."""
    t, u32 = _time_of(data)
    if len(data) < 16:
        raise ValueError("Header without frame_id")
    (n,) = u32.unpack_from(data, 12)
    if n < 1 or 16 + n > len(data) or data[16 + n - 1] != 0:
        raise ValueError(f"Header frame_id of length {n} does not fit the message")
    return t, data[16 : 16 + n - 1].decode()
