"""A role of the step plan as a lock-stepped node: phases, subscriptions and publications derived
from the plan (:mod:`maglev_cosim.plan`) and the topic table (:mod:`maglev_interfaces.topics`).

For its role, a node

* subscribes to every topic that carries a signal one of its phases consumes,
* runs the role's phases in plan order, each once every input topic has its message for the step,
* publishes, after each phase, the topics the table assigns to that phase and to this node.
"""

from __future__ import annotations

import time
from typing import Any, Callable

from maglev_cosim.bringup import RunModels
from maglev_cosim.plan import PhaseSpec, phases_of
from maglev_interfaces import msgs
from maglev_interfaces import topics as T
from maglev_interfaces.lockstep import check_finite
from maglev_nodes.signals import DECODERS, TopicLayout, before_and_after, encode_topic
from maglev_runtime.bus.base import Bus
from maglev_runtime.lockstep import LockstepNode, Phase
from maglev_runtime.recording.feed import RecordFeed


class RoleNode:
    """One role object (``maglev_cosim.roles.*Role``) wired to topics under the lock step.

    Parameters
    ----------
    bus : the bus the node lives on
    role : the role object whose phase methods run
    node_name : the node's name (the topic table's publisher names)
    models : the run's cores (topic layouts, step, number of steps)
    linger_s : once its run ended, how long the node waits for the clock's stop [s]
    diag_extra : extra key/values for the node's /diagnostics
    """

    def __init__(
        self,
        bus: Bus,
        role: Any,
        node_name: str,
        models: RunModels,
        linger_s: float = 10.0,
        diag_extra: Callable[[], dict] | None = None,
    ) -> None:
        self.role = role
        self.layout = TopicLayout(models)
        table = T.run_topics(len(models.groups), models.shape.magnet_model)
        specs = phases_of(role.role)
        consumed = {s for p in specs for s in p.consumes}
        inputs = [t for t in table if t.signal in consumed]
        self._inputs_of = {
            p.key: tuple(t.name for t in inputs if t.signal in p.consumes) for p in specs
        }
        self._outputs_of = {
            p.key: [t.name for t in table if t.publisher == node_name and t.phase == p.key]
            for p in specs
        }
        self._codecs = {
            t.name: self.layout.codec(t.name)
            for t in table
            if t in inputs or t.publisher == node_name
        }
        validators = {t.name: check_finite(t.name, self._codecs[t.name].fields) for t in inputs}
        self.ls = LockstepNode(
            bus,
            node_name,
            models.shape.h_ns,
            models.n_steps,
            {t.name: self._codecs[t.name] for t in inputs},
            [Phase(p.name, self._inputs_of[p.key], self._phase_runner(p)) for p in specs],
            validators,
            diag_extra=diag_extra,
            linger_s=linger_s,
        )
        self._pubs = {
            topic: self.ls.create_publisher(topic, msgs.JOINT_STATE)
            for key in self._outputs_of
            for topic in self._outputs_of[key]
        }
        #: the process's record feed, if it feeds the recorder (:meth:`feed_to`)
        self.feed: RecordFeed | None = None
        self.ls.declare_ready()

    def feed_to(self, feed: RecordFeed) -> None:
        """Also hand every published message to ``feed`` (its process feeds the recorder)."""
        self.feed = feed

    @property
    def subscriptions(self) -> list[str]:
        """The data topics this node subscribes to."""
        return sorted({t for ts in self._inputs_of.values() for t in ts})

    @property
    def publications(self) -> list[str]:
        """The data topics this node publishes."""
        return list(self._pubs)

    def _phase_runner(self, spec: PhaseSpec) -> Callable[[int, dict[str, Any]], None]:
        method = getattr(self.role, spec.name)
        outputs = self._outputs_of[spec.key]
        before, after = before_and_after(outputs)
        h_ns = self.layout.h_ns

        def run(k: int, data: dict[str, Any]) -> None:
            ins = {s: DECODERS[s](data, k, self.layout) for s in spec.consumes}
            self._publish(before, k * h_ns, ins, {})
            outs = method(k, ins)  # may raise PhysicalFailure: then nothing of step k is published
            self._publish(after, k * h_ns, ins, outs)

        return run

    def _publish(self, topics: list[str], t_ns: int, ins: dict, outs: dict) -> None:
        counters = self.ls.counters
        for topic in topics:
            t0 = time.perf_counter()
            data = encode_topic(topic, self._codecs[topic], t_ns, self.role, ins, outs)
            counters.encode_s += time.perf_counter() - t0
            self._pubs[topic].publish_cdr(data)
            if self.feed is not None:  # the hand-off (and a publish of a complete step) counts
                t0 = time.perf_counter()
                self.feed.add(t_ns, topic, data)
                counters.publish_s += time.perf_counter() - t0
