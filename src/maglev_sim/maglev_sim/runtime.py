"""Lock-step runtime shared by every node: step grants, per-step inboxes, acknowledgements.

Protocol (docs/runtime.md):

* The sim clock publishes ``/maglev/step_grant`` (rosgraph_msgs/Clock, reliable, lossless):
  the sim time of the highest step a node may compute.  It grants only after every expected
  node is discovered, and keeps at most ``window`` steps ahead of the slowest node.
* A node's step consists of ordered *phases*; a phase of step k runs once the step is
  granted and a message stamped t_k has arrived on each of the phase's input topics.
  Messages stamped for another step wait in the inbox of their step; a second message
  for the same topic and step, or one for a step already done, is a contract violation
  that stops the run.
* After its last phase of step k a node publishes ``/maglev/step_done``
  (std_msgs/Header: stamp t_k, frame_id = node name).
* ``/maglev/run_control`` (std_msgs/String, JSON ``{"cmd": "stop", "reason": ...}``) ends the run.

Data never travels on /clock, which ROS tools subscribe to best-effort.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from maglev_sim import msgs
from maglev_sim.bus.base import QOS_CLOCK, QOS_LOCKSTEP, Bus, Node

TOPIC_GRANT = "/maglev/step_grant"
TOPIC_DONE = "/maglev/step_done"
TOPIC_CONTROL = "/maglev/run_control"
TOPIC_CLOCK = "/clock"
TOPIC_DIAGNOSTICS = "/diagnostics"

HEADER = "std_msgs/msg/Header"
STRING = "std_msgs/msg/String"


class ContractViolation(RuntimeError):
    """A message that breaks the topic contract (length, names, finiteness, stamp)."""


class RunStopped(RuntimeError):
    """The sim clock stopped the run (normally or because of a failure elsewhere)."""


def step_of(t_ns: int, h_ns: int) -> int:
    k, rem = divmod(int(t_ns), int(h_ns))
    if rem:
        raise ContractViolation(f"stamp {t_ns} ns is not a multiple of the step {h_ns} ns")
    return k


def stamp_ns(msg: Any) -> int:
    if hasattr(msg, "header"):
        return msgs.stamp_ns(msg.header.stamp)
    if hasattr(msg, "clock"):
        return msgs.stamp_ns(msg.clock)
    return msgs.stamp_ns(msg.stamp)


@dataclass
class Phase:
    """One part of a node's step: runs when all ``inputs`` stamped k are there."""

    name: str
    inputs: tuple[str, ...]
    run: Callable[[int, dict[str, Any]], None]


@dataclass
class NodeCounters:
    steps: int = 0
    compute_s: float = 0.0
    wait_s: float = 0.0
    messages_in: int = 0
    phase_s: dict = field(default_factory=dict)


class LockstepNode:
    """Drives a node's phases in lock step.  Single threaded: call :meth:`poll` in a loop.

    Parameters
    ----------
    bus, name : the bus and this node's name (namespace "/")
    h_ns : step length [ns]
    n_steps : steps of the run
    subscriptions : {topic: JointStateCodec} of the data inputs (raw CDR, decoded and checked
        against the topic's fixed layout by the codec)
    phases : the ordered phases of one step
    validators : optional {topic: callable(msg, k)} raising ContractViolation
    """

    def __init__(self, bus: Bus, name: str, h_ns: int, n_steps: int, subscriptions: dict[str, Any],
                 phases: list[Phase], validators: dict[str, Callable[[Any, int], None]] | None = None) -> None:
        self.bus = bus
        self.name = name
        self.h_ns = int(h_ns)
        self.n_steps = int(n_steps)
        self.phases = phases
        self.validators = validators or {}
        self.node: Node = bus.create_node(name)
        self.inbox: dict[str, dict[int, Any]] = {t: {} for t in subscriptions}
        self.k = 0
        self.phase_idx = 0
        self.granted = -1
        self.stopped: str | None = None
        self.error: str | None = None
        self.counters = NodeCounters()
        for topic, codec in subscriptions.items():
            self.node.create_subscription(topic, msgs.JOINT_STATE, self._make_cb(topic, codec), QOS_LOCKSTEP,
                                          raw=True)
        self.node.create_subscription(TOPIC_GRANT, msgs.CLOCK, self._on_grant, QOS_LOCKSTEP)
        self.node.create_subscription(TOPIC_CONTROL, STRING, self._on_control, QOS_LOCKSTEP)
        self._done_pub = self.node.create_publisher(TOPIC_DONE, HEADER, QOS_LOCKSTEP)
        self._Header = msgs.msg_class(HEADER)

    # ---------------------------------------------------------------- inputs
    def _make_cb(self, topic: str, codec):
        def cb(data: bytes) -> None:
            self.counters.messages_in += 1
            try:
                try:
                    msg = codec.decode(data)
                except ValueError as exc:
                    raise ContractViolation(f"{self.name}: message on {topic} rejected: {exc}") from None
                k = step_of(msg.t_ns, self.h_ns)
                if k < self.k or (k == self.k and self._consumed(topic)):
                    raise ContractViolation(f"{self.name}: message on {topic} stamped for step {k} "
                                            f"arrived after that step was consumed (now at step {self.k})")
                box = self.inbox[topic]
                if k in box:
                    raise ContractViolation(f"{self.name}: second message on {topic} for step {k}")
                if topic in self.validators:
                    self.validators[topic](msg, k)
                box[k] = msg
            except ContractViolation as exc:
                self.error = str(exc)
        return cb

    def _consumed(self, topic: str) -> bool:
        return any(topic in ph.inputs for ph in self.phases[: self.phase_idx])

    def _on_grant(self, msg: Any) -> None:
        self.granted = max(self.granted, step_of(msgs.stamp_ns(msg.clock), self.h_ns))

    def _on_control(self, msg: Any) -> None:
        try:
            cmd = json.loads(msg.data)
        except ValueError:
            return
        if cmd.get("cmd") == "stop":
            self.stopped = str(cmd.get("reason", "stopped"))

    # --------------------------------------------------------------- running
    @property
    def finished(self) -> bool:
        return self.k >= self.n_steps

    def poll(self, timeout_s: float = 0.05) -> bool:
        """Deliver messages and run every phase that is ready.  False once the node is done."""
        t0 = time.perf_counter()
        self.bus.spin_once(timeout_s if not self._ready() else 0.0)
        self.counters.wait_s += time.perf_counter() - t0
        if self.error:
            return False
        while not self.finished and self._ready():
            self._run_phase()
            if self.error:
                return False
        return not (self.finished or self.stopped)

    def _ready(self) -> bool:
        if self.finished or self.k > self.granted:
            return False
        ph = self.phases[self.phase_idx]
        return all(self.k in self.inbox[t] for t in ph.inputs)

    def _run_phase(self) -> None:
        ph = self.phases[self.phase_idx]
        k = self.k
        data = {t: self.inbox[t].pop(k) for t in ph.inputs}
        t0 = time.perf_counter()
        try:
            ph.run(k, data)
        except ContractViolation as exc:
            self.error = str(exc)
            return
        dt = time.perf_counter() - t0
        self.counters.compute_s += dt
        self.counters.phase_s[ph.name] = self.counters.phase_s.get(ph.name, 0.0) + dt
        self.phase_idx += 1
        if self.phase_idx == len(self.phases):
            self.phase_idx = 0
            self.k += 1
            self.counters.steps += 1
            hdr = self._Header(stamp=msgs.stamp(k * self.h_ns), frame_id=self.name)
            self._done_pub.publish(hdr)

    def destroy(self) -> None:
        self.node.destroy()


def check_finite(topic: str, fields: tuple[str, ...]):
    """Validator: the given fields of a decoded JointState are finite (names and lengths are
    already guaranteed by the topic's codec)."""

    def validate(msg: Any, k: int) -> None:
        for f in fields:
            arr = getattr(msg, f)
            if not np.all(np.isfinite(arr)):
                bad = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise ContractViolation(f"{topic} for step {k}: '{f}'[{bad}] = {arr[bad]} is not finite")
    return validate


def h_ns_of(h_s: float) -> int:
    h_ns = int(round(h_s * 1e9))
    if h_ns <= 0 or not math.isclose(h_ns, h_s * 1e9, rel_tol=1e-9, abs_tol=0.5):
        raise ValueError(f"step {h_s} s is not a whole number of nanoseconds")
    return h_ns
