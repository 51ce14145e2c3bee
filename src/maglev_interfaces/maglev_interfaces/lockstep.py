"""The lock-step protocol's part of the topic contract: its topics, messages and checks.

* ``/maglev/step_grant`` (rosgraph_msgs/Clock, reliable, lossless): the sim time of the highest
  step a node may compute;
* ``/maglev/step_done`` (std_msgs/Header: stamp t_k, frame_id = node name, or the names of a
  container's nodes comma separated): "I (we) finished step k"; a process that feeds the
  recorder sends it as the last item of its record feed message
  (:mod:`maglev_interfaces.record_feed`) instead;
* ``/maglev/run_control`` (std_msgs/String, JSON):
  ``{"cmd": "fail", "from": node, "kind": "physical"|"contract"|"error", "step": k, "reason":
  ...}``
  from a node to the clock, ``{"cmd": "stop", "from": "sim_clock", "status": ..., ...}`` from the
  clock to everyone: the run is over;
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray): every node's counters;
* ``/clock`` (rosgraph_msgs/Clock, best effort) for ROS tools; data never travels on it.

Every data message carries the sim time t_k = k h of its step in ``header.stamp`` (integer ns).
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any, Callable

import numpy as np

from maglev_interfaces import msgs

TOPIC_GRANT = "/maglev/step_grant"
TOPIC_DONE = "/maglev/step_done"
TOPIC_CONTROL = "/maglev/run_control"
TOPIC_CLOCK = "/clock"
TOPIC_DIAGNOSTICS = "/diagnostics"

HEADER = "std_msgs/msg/Header"
STRING = "std_msgs/msg/String"
#: the sim clock's node name (the coordinator of a run)
CLOCK_NODE = "sim_clock"

#: kinds of failure a node reports; "physical" is a result (the run was unstable), not a crash
FAIL_KINDS = ("physical", "contract", "error")


class ContractViolation(RuntimeError):
    """A message that breaks the topic contract (length, names, finiteness, stamp)."""


class AcknowledgementLost(RuntimeError):
    """A node's step acknowledgement cannot reach the clock (its record feed cannot complete the
    step it carries): the node fails naming the cause instead of leaving the clock to stall.
    """


class PhysicalFailure(RuntimeError):
    """The simulated system left its safe envelope (gap window, contact, non-finite state).

    Raised by a phase of a step; the node reports it with kind ``physical`` and the run ends as
    unstable: a result, not a crash.
    """


def h_ns_of(h_s: float) -> int:
    """Step [s] -> integer nanoseconds; ValueError unless it is a whole number of ns."""
    h_ns = int(round(h_s * 1e9))
    if h_ns <= 0 or not math.isclose(h_ns, h_s * 1e9, rel_tol=1e-9, abs_tol=0.5):
        raise ValueError(f"step {h_s} s is not a whole number of nanoseconds")
    return h_ns


def step_of(t_ns: int, h_ns: int) -> int:
    """Step index of a stamp [ns]; ContractViolation unless it is a whole multiple of ``h_ns``."""
    k, rem = divmod(int(t_ns), int(h_ns))
    if rem:
        raise ContractViolation(f"stamp {t_ns} ns is not a multiple of the step {h_ns} ns")
    return k


def control_msg(**fields: Any):
    """A std_msgs/String carrying the JSON of one run-control command."""
    return msgs.msg_class(STRING)(data=json.dumps(fields, sort_keys=True))


def parse_control(msg: Any) -> dict | None:
    """The command of a run-control message, or None if it is not one."""
    try:
        cmd = json.loads(msg.data)
    except (ValueError, AttributeError):
        return None
    return cmd if isinstance(cmd, dict) else None


def diagnostic_array(
    t_ns: int, name: str, values: dict[str, Any], level: int = 0, message: str = ""
):
    """diagnostic_msgs/DiagnosticArray with one status named ``name`` and string key/values."""
    Arr = msgs.msg_class(msgs.DIAGNOSTIC_ARRAY)
    Status = msgs.msg_class("diagnostic_msgs/msg/DiagnosticStatus")
    KV = msgs.msg_class("diagnostic_msgs/msg/KeyValue")
    Header = msgs.msg_class(HEADER)
    kvs = [
        KV(key=str(k), value=(f"{v:.9g}" if isinstance(v, float) else str(v)))
        for k, v in values.items()
    ]
    st = Status(level=int(level), name=name, message=message, hardware_id="maglev", values=kvs)
    return Arr(header=Header(stamp=msgs.stamp(t_ns), frame_id=""), status=[st])


def diagnostics_values(msg: Any) -> dict[str, dict[str, str]]:
    """{status name: {key: value}} of a decoded DiagnosticArray."""
    return {st.name: {kv.key: kv.value for kv in st.values} for st in msg.status}


def all_finite(*arrays: np.ndarray) -> bool:
    """True if every element of every array is finite.

    Exact, and one reduction on the hot path: the sum of finite numbers is finite unless it
    overflows, and only then (or with a NaN/inf present) are the elements checked.  Several
    arrays are joined first: one reduction over all of them costs less than one per array.
    """
    if len(arrays) == 1:
        a = arrays[0]
    else:
        a = np.concatenate(arrays, axis=None)  # flattened
    return math.isfinite(np.add.reduce(a, axis=None)) or bool(np.isfinite(a).all())


@functools.lru_cache(maxsize=1024)
def check_finite(topic: str, fields: tuple[str, ...]) -> Callable[[Any, int], None]:
    """Validator: the given fields of a decoded JointState are finite (names and lengths are
    already guaranteed by the topic's codec); raises ContractViolation naming the element.

    One validator per topic and fields in a process, which remembers the last message it
    passed: a decoded message is immutable (read-only arrays) and the nodes of a process share
    one (``JointStateCodec.decode``), so it is checked once, not once per subscriber.
    """
    passed: list[Any] = [None]

    def validate(msg: Any, k: int) -> None:
        if msg is passed[0]:
            return
        # the codec's verdict on the whole message, else one reduction over the fields
        if not getattr(msg, "finite", False) and not all_finite(
            *[getattr(msg, f) for f in fields]
        ):
            for f in fields:
                arr = getattr(msg, f)
                if not all_finite(arr):
                    bad = int(np.flatnonzero(~np.isfinite(arr))[0])
                    raise ContractViolation(
                        f"{topic} for step {k}: '{f}'[{bad}] = {arr[bad]} is not finite"
                    )
        passed[0] = msg

    return validate
