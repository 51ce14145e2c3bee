"""Zenoh bus speaking the rmw_zenoh wire format (eclipse-zenoh 1.10).

One :class:`ZenohBus` is one Zenoh session (one ROS 2 "context"): its nodes,
publishers and subscriptions declare rmw_zenoh liveliness tokens, data goes on
``<domain>/<topic>/<dds type>/<RIHS01>`` keys as CDR with the 33-byte
attachment, so ``ros2 topic list/echo`` on rmw_zenoh_cpp sees them.

Threading: Zenoh calls our callbacks on its own threads; they only append to
one thread-safe FIFO.  :meth:`ZenohBus.spin_once` drains it on the caller's
thread (decode, sequence check, user callback), so node logic stays single
threaded.  Order is preserved per key (per publisher), not across keys.

Observers and participants: every publisher sends each sample on the rmw_zenoh data
key, DROP under congestion (ROS 2 tools and every non-keep_all subscription receive
it: a slow observer never holds the run back), and on the lock-step key
``@maglev/<domain>/...`` (BLOCK when reliable: lossless), which only keep_all
subscriptions (the nodes' inputs, the lock-step topics, the recorder) take.
transient_local uses Zenoh's advanced publisher/subscriber, as rmw_zenoh does.

Intra-process delivery (``intra_process=True``, a composed layout's container): the bus hands
each sample to the subscriptions of its own nodes itself, through the same FIFO and the same
dispatch (bytes, attachment, sequence check), and Zenoh carries it only to other sessions
(publishers with ``allowed_destination=REMOTE``, subscribers with ``allowed_origin=REMOTE``):
a sample between two nodes of one process never enters Zenoh, as with rclcpp's intra-process
communication.  The graph is unchanged: every node, publisher and subscription still declares
its token.

Session: client mode connecting to the router (see :mod:`maglev_runtime.bus.router`),
or peer mode listening on ``tcp/127.0.0.1:0``; multicast scouting always off.

Graph: a liveliness subscriber keeps every token of the domain, parsed by
:func:`maglev_runtime.bus.rmw_zenoh.parse_token`; :meth:`ZenohBus.graph`
returns them as the generic :class:`~maglev_runtime.bus.base.Graph`
(a :class:`ZenohGraph`, which also keeps the parsed tokens for wire-level
details such as the DDS type name, type hash, entity id and the token itself).
"""

from __future__ import annotations

import itertools
import json
import os
import queue
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator

import zenoh
import zenoh.ext

from maglev_interfaces.msgs import deserialize
from maglev_runtime.bus import rmw_zenoh as wire
from maglev_runtime.bus.base import (
    NODE,
    PUBLISHER,
    QOS_LOCKSTEP,
    SUBSCRIPTION,
    Bus,
    Endpoint,
    Graph,
    Node,
    NodeCallback,
    Publisher,
    QoS,
    Subscription,
)
from maglev_runtime.bus.router import DEFAULT_ROUTER, RouterHandle, load_config_file

if TYPE_CHECKING:
    import zenoh


#: the Zenoh runtime's thread layout for the processes of a run on a small machine (the
#: ``ZENOH_RUNTIME`` environment variable, read when Zenoh starts in a process): the receive and
#: accept tasks hand over to the application pool, which has one worker thread.  Measured on
#: 2 cores (bench/README.md): the reference run +8–24 % RTF per node, +5–25 % composed.
RUNTIME_SMALL_MACHINE = "(rx: (handover: app), acc: (handover: app), app: (worker_threads: 1))"


def run_environment(env: dict[str, str]) -> dict[str, str]:
    """``env`` for a process of a run: :data:`RUNTIME_SMALL_MACHINE` unless ``env`` sets its
    own ``ZENOH_RUNTIME``.
    """
    return {**env, "ZENOH_RUNTIME": env.get("ZENOH_RUNTIME") or RUNTIME_SMALL_MACHINE}


def resolve_domain_id(domain_id: int | None) -> int:
    """Constructor argument, else ``ROS_DOMAIN_ID``, else 0."""
    if domain_id is None:
        env = os.environ.get("ROS_DOMAIN_ID", "").strip()
        if env == "":
            return 0
        if not env.isdigit() or not 0 <= int(env) <= 232:
            raise ValueError(f"ROS_DOMAIN_ID must be an integer in [0, 232], got {env!r}")
        return int(env)
    if not isinstance(domain_id, int) or not 0 <= domain_id <= 232:
        raise ValueError(f"domain_id must be an integer in [0, 232], got {domain_id!r}")
    return domain_id


def session_config(
    mode: str = "client",
    connect: Iterable[str] = (DEFAULT_ROUTER,),
    listen: Iterable[str] | None = None,
    extra_json5: dict[str, str] | None = None,
    config_file: str | None = None,
) -> zenoh.Config:
    """Zenoh session config built in code (no environment), optionally on top of a JSON5 file
    with TLS / user-password settings (``config_file``, docs/security.md): mode, endpoints and
    scouting are always set here, so a file cannot open a listening socket or multicast.

    Parameters
    ----------
    mode : "client" (default: talks only to the router) or "peer"
    connect : endpoints to connect to (the router)
    listen : endpoints to listen on; None -> nothing for a client,
        ``tcp/127.0.0.1:0`` for a peer (loopback only, OS-chosen port)
    extra_json5 : further ``key -> JSON5 value`` inserts (user configuration)
    """
    if mode not in ("client", "peer"):
        raise ValueError(f"zenoh session mode must be 'client' or 'peer', got {mode!r}")
    if listen is None:
        listen = [] if mode == "client" else ["tcp/127.0.0.1:0"]
    if config_file is not None:
        conf = load_config_file(config_file)
    else:
        conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # peers learn each other's (loopback) locators from the router, as rmw_zenoh's sessions do
    conf.insert_json5("scouting/gossip/enabled", "true" if mode == "peer" else "false")
    for key, value in (extra_json5 or {}).items():
        conf.insert_json5(key, value)
    return conf


# : rmw_zenoh entity kind -> generic :attr:`Endpoint.kind` (services and clients are not in the
# Graph)
_KINDS = {wire.NODE: NODE, wire.PUBLISHER: PUBLISHER, wire.SUBSCRIPTION: SUBSCRIPTION}


def to_endpoint(ent: wire.Entity) -> Endpoint | None:
    """The generic graph entry of a parsed liveliness token; None for services and clients."""
    kind = _KINDS.get(ent.kind)
    if kind is None:
        return None
    return Endpoint(
        kind, ent.namespace, ent.node_name, ent.node_key, ent.topic, ent.msg_type, ent.qos
    )


@dataclass(frozen=True)
class ZenohGraph(Graph):
    """A :class:`~maglev_runtime.bus.base.Graph` built from rmw_zenoh liveliness tokens.

    ``tokens[i]`` is the parsed token of ``entities[i]`` (same length, same
    order), for wire-level details that the generic graph does not carry
    (``token``, ``domain_id``, ``zid``, ``entity_id``, ``enclave``,
    ``dds_type``, ``type_hash``).
    """

    tokens: tuple[wire.Entity, ...] = ()

    @classmethod
    def from_tokens(cls, tokens: Iterable[wire.Entity]) -> "ZenohGraph":
        pairs = [(to_endpoint(t), t) for t in tokens]
        pairs = [(e, t) for e, t in pairs if e is not None]
        return cls(tuple(e for e, _ in pairs), tuple(t for _, t in pairs))

    def publisher_tokens(self, topic: str) -> list[wire.Entity]:
        """Parsed tokens of the publishers on ``topic`` (the order of :meth:`publishers`)."""
        return [t for t in self.tokens if t.kind == wire.PUBLISHER and t.topic == topic]

    def subscriber_tokens(self, topic: str) -> list[wire.Entity]:
        """Parsed tokens of the subscriptions on ``topic`` (the order of :meth:`subscribers`)."""
        return [t for t in self.tokens if t.kind == wire.SUBSCRIPTION and t.topic == topic]


def _ccontrol(block: bool) -> "zenoh.CongestionControl":
    return zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP


def _reliability(qos: QoS) -> "zenoh.Reliability":
    if qos.reliability == "reliable":
        return zenoh.Reliability.RELIABLE
    return zenoh.Reliability.BEST_EFFORT


def _locality(remote_only: bool) -> "zenoh.Locality":
    return zenoh.Locality.REMOTE if remote_only else zenoh.Locality.ANY


def _declare_publisher(
    session, key: str, qos: QoS, block: bool, express: bool, remote_only: bool = False
):
    """A Zenoh publisher on ``key``; for transient_local an advanced publisher whose cache keeps
    the last ``depth`` samples for late joiners, with sample-miss detection (500 ms sporadic
    heartbeat) when reliable, as rmw_zenoh's ``PublisherData::make`` declares it.
    ``remote_only``: to other sessions only (intra-process delivery does the local ones).
    """
    opts = dict(
        congestion_control=_ccontrol(block),
        reliability=_reliability(qos),
        express=express,
        allowed_destination=_locality(remote_only),
    )
    if qos.durability != "transient_local":
        return session.declare_publisher(key, **opts)
    q = wire.best_available_qos(qos)
    miss = (
        zenoh.ext.MissDetectionConfig(sporadic_heartbeat=0.5)
        if qos.reliability == "reliable"
        else None
    )
    return zenoh.ext.declare_advanced_publisher(
        session,
        key,
        cache=zenoh.ext.CacheConfig(q.depth),
        sample_miss_detection=miss,
        publisher_detection=True,
        **opts,
    )


def _declare_subscriber(session, key: str, qos: QoS, callback, remote_only: bool = False):
    """A Zenoh subscriber on ``key``; for transient_local an advanced subscriber that detects
    late publishers and queries their caches for up to ``depth`` samples (and recovers missed
    samples when reliable), as rmw_zenoh's ``SubscriptionData::init`` declares it.
    ``remote_only``: samples of other sessions only (intra-process delivery brings the local
    ones).
    """
    origin = _locality(remote_only)
    if qos.durability != "transient_local":
        return session.declare_subscriber(key, callback, allowed_origin=origin)
    q = wire.best_available_qos(qos)
    return zenoh.ext.declare_advanced_subscriber(
        session,
        key,
        callback,
        history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=q.depth),
        recovery=zenoh.ext.RecoveryConfig(heartbeat=True)
        if qos.reliability == "reliable"
        else None,
        subscriber_detection=True,
        allowed_origin=origin,
    )


def _queueing(push: Callable, fn: Callable) -> Callable:
    """A Zenoh callback that copies the sample out and queues ``fn(payload, attachment,
    received_ns)`` for :meth:`ZenohBus.spin_once`: nothing else runs on the Zenoh thread.
    """

    def on_sample(sample) -> None:
        att = sample.attachment
        push(
            (
                fn,
                (
                    sample.payload.to_bytes(),
                    att.to_bytes() if att is not None else None,
                    time.time_ns(),
                ),
            )
        )

    return on_sample


class _ZenohPublisher(Publisher):
    """Every sample goes out twice, with the same attachment (sequence number, GID):

    * on the rmw_zenoh data key, the copy that ROS tools and any other observer receive:
      congestion control DROP (announced as :func:`~maglev_runtime.bus.rmw_zenoh.observer_qos`,
      for which rmw_zenoh itself drops), so a slow or stuck observer never holds this
      publisher back;
    * on :func:`~maglev_runtime.bus.rmw_zenoh.lockstep_key`, the lossless copy for this
      project's keep_all subscriptions (the lock-step's participants: the nodes' inputs, the
      recorder): BLOCK when reliable.

    A copy nobody subscribes to costs no traffic (Zenoh's write-side filtering: ~0.6 us per put
    measured with a router and no subscriber, vs ~3 us with one).
    """

    def __init__(self, node: "_ZenohNode", topic: str, msg_type: str, qos: QoS) -> None:
        bus = self._bus = node._bus
        self.topic, self.msg_type, self.qos = topic, msg_type, qos
        self.key = wire.topic_key(bus.domain_id, topic, msg_type)
        self.lockstep_key = wire.lockstep_key(bus.domain_id, topic, msg_type)
        #: the profile announced in the token (what the ROS graph sees of this publisher)
        self.announced_qos = wire.observer_qos(qos)
        self.token_key = wire.endpoint_token(
            wire.PUBLISHER,
            bus.domain_id,
            bus.zid,
            node.node_id,
            bus._next_id(),
            node.namespace,
            node.name,
            topic,
            msg_type,
            self.announced_qos,
            enclave=bus.enclave,
        )
        self.gid = wire.gid_for_token(self.token_key)
        self._dds_type, self._hash = wire.dds_type_name(msg_type), wire.type_hash(msg_type)
        session, remote_only = bus._session, bus.intra_process
        # observers' copy: upstream's congestion rule for the announced profile (always DROP)
        self._pub = _declare_publisher(
            session,
            self.key,
            qos,
            wire.congestion_blocks(self.announced_qos),
            bus.express,
            remote_only,
        )
        # participants' copy: lossless where the lock-step needs it (block, never drop)
        self._ls_pub = _declare_publisher(
            session,
            self.lockstep_key,
            qos,
            qos.reliability == "reliable",
            bus.express,
            remote_only,
        )
        #: this process's subscriptions on this topic (intra-process delivery), else None
        self._local = bus._local_subs.setdefault(topic, []) if remote_only else None
        self._token = session.liveliness().declare_token(self.token_key)
        self._seq = itertools.count(1)  # rmw_zenoh: first sample has sequence number 1
        self._closed = False

    _poll_s = 0.005  # wait_for_subscribers

    def publish_cdr(self, data: bytes) -> None:
        if self._closed:
            raise RuntimeError(f"publisher on {self.topic} was destroyed")
        att = wire.encode_attachment(next(self._seq), time.time_ns(), self.gid)
        data = data if isinstance(data, bytes) else bytes(data)
        if self._local:
            self._bus._deliver_local(self._local, self.msg_type, data, att)
        self._ls_pub.put(data, attachment=att)  # participants first: they are waiting for it
        self._pub.put(data, attachment=att)

    def subscriber_count(self) -> int:
        """Subscriptions on this topic and type seen in the graph (liveliness tokens).

        The token is the signal (not Zenoh's ``matching_status``, which also counts Zenoh
        subscribers that are no ROS subscriptions): a subscription declares its Zenoh
        subscriber (on the data key, or on the lock-step key for a keep_all one) before its
        token, and both travel the same route, so once the token is seen here the router can
        already forward our samples to it.
        """
        return sum(1 for _ in self._subscriptions())

    def _subscriptions(self) -> Iterator[wire.Entity]:
        """The graph's subscriptions on this topic and type (their liveliness tokens)."""
        topic, dds_type, hash_ = self.topic, self._dds_type, self._hash
        for e in self._bus._cached_tokens():
            if (
                e.kind == wire.SUBSCRIPTION
                and e.topic == topic
                and e.dds_type == dds_type
                and e.type_hash == hash_
            ):
                yield e

    def wait_for_subscribers(self, timeout_s: float, count: int = 1) -> bool:
        """As :meth:`Publisher.wait_for_subscribers`; if a lossless (keep_all) subscription is
        among them, also until Zenoh matches the lock-step copy's publisher (its own signal that
        a sample will be routed), not only the subscription's token: the condition under which
        a first lossless sample cannot be lost.  (Whether the token can overtake the route was
        never observed: the losses in test_recorder_over_zenoh that prompted this were of its
        observer recorder, keep_last, whose DROP copy Zenoh may drop under congestion.)
        """
        deadline = time.monotonic() + timeout_s
        if not super().wait_for_subscribers(timeout_s, count):
            return False
        lossless = any(
            e.qos is not None and e.qos.history == "keep_all" for e in self._subscriptions()
        )
        while lossless and not self._ls_pub.matching_status.matching:
            if time.monotonic() > deadline:
                return False
            time.sleep(self._poll_s)
        return True

    def destroy(self) -> None:
        """Withdraw the token and undeclare the Zenoh publisher; publishing afterwards raises."""
        if not self._closed:
            self._closed = True
            self._token.undeclare()
            self._pub.undeclare()
            self._ls_pub.undeclare()


@dataclass(frozen=True)
class SampleInfo:
    """Metadata of the sample being delivered (``Subscription.last_info``)."""

    sequence_number: int
    source_timestamp_ns: int
    gid: bytes
    received_ns: int


class _ZenohSubscription(Subscription):
    def __init__(
        self, node: "_ZenohNode", topic: str, msg_type: str, callback, qos: QoS, raw: bool
    ) -> None:
        bus = node._bus
        self.topic, self.msg_type, self.qos, self.callback, self.raw = (
            topic,
            msg_type,
            qos,
            callback,
            raw,
        )
        #: a keep_all subscription is a lock-step participant: it takes the lossless copies
        #: (:func:`~maglev_runtime.bus.rmw_zenoh.lockstep_key`) of this project's publishers;
        #: any other one is an observer on the rmw_zenoh data key (what ROS publishers send)
        self.lossless = qos.history == "keep_all"
        self.key = (wire.lockstep_key if self.lossless else wire.topic_key)(
            bus.domain_id, topic, msg_type
        )
        self.token_key = wire.endpoint_token(
            wire.SUBSCRIPTION,
            bus.domain_id,
            bus.zid,
            node.node_id,
            bus._next_id(),
            node.namespace,
            node.name,
            topic,
            msg_type,
            qos,
            enclave=bus.enclave,
        )
        #: info of the sample whose callback is running (None if it came without attachment)
        self.last_info: SampleInfo | None = None
        #: samples delivered, and samples missing by sequence-number gaps (per publisher GID)
        self.received = 0
        self.lost = 0
        self._last_seq: dict[bytes, int] = {}
        self.active = True
        if bus.intra_process:  # remote samples through the bus's one feed of this key
            self._feed: _RemoteFeed | None = bus._feed(self.key, qos)
            self._feed.subs.append(self)
            #: the bus's subscriptions on this topic, which its publishers deliver to
            self._local = bus._local_subs.setdefault(topic, [])
            self._local.append(self)
        else:
            self._feed = None
            on_sample = _queueing(bus._queue.put, self._dispatch)
            self._sub = _declare_subscriber(bus._session, self.key, qos, on_sample)
        # token after the subscriber: whoever sees the token can already reach it
        self._token = bus._session.liveliness().declare_token(self.token_key)

    def _dispatch(self, payload: bytes, att: bytes | None, received_ns: int) -> bool:
        if not self.active:
            return False
        info = None
        if att is not None:
            try:
                a = wire.decode_attachment(att)
            except ValueError:
                a = None
            if a is not None:
                info = SampleInfo(a.sequence_number, a.source_timestamp_ns, a.gid, received_ns)
                prev = self._last_seq.get(a.gid)
                if prev is not None and a.sequence_number > prev + 1:
                    self.lost += a.sequence_number - prev - 1
                self._last_seq[a.gid] = a.sequence_number
        self.last_info = info
        self.received += 1
        if self.raw:
            self.callback(payload)
        else:
            self.callback(deserialize(payload, self.msg_type))
        return True

    def destroy(self) -> None:
        """Withdraw the token and undeclare the Zenoh subscriber; queued samples are dropped."""
        if self.active:
            self.active = False
            self._token.undeclare()
            if self._feed is not None:
                self._local.remove(self)
                self._feed.leave(self)
            else:
                self._sub.undeclare()


class _RemoteFeed:
    """The one Zenoh subscriber of an intra-process bus on one key and QoS: a sample from
    another process crosses into this one once, and each of the bus's subscriptions on that key
    gets it from the FIFO (as ROS 2 containers share a subscription per topic).
    """

    def __init__(self, bus: "ZenohBus", key: str, qos: QoS) -> None:
        self._bus, self._id = bus, (key, qos)
        self.subs: list[_ZenohSubscription] = []
        on_sample = _queueing(bus._queue.put, self._fan_out)
        self._sub = _declare_subscriber(bus._session, key, qos, on_sample, remote_only=True)

    def _fan_out(self, payload: bytes, att: bytes | None, received_ns: int) -> bool:
        delivered = False
        for sub in list(self.subs):
            delivered = sub._dispatch(payload, att, received_ns) is not False or delivered
        return delivered

    def leave(self, sub: "_ZenohSubscription") -> None:
        """``sub`` is destroyed; the last one to leave undeclares the Zenoh subscriber."""
        if sub in self.subs:
            self.subs.remove(sub)
        if not self.subs:
            self._bus._feeds.pop(self._id, None)
            self._sub.undeclare()


class _ZenohNode(Node):
    def __init__(self, bus: "ZenohBus", name: str, namespace: str) -> None:
        wire.validate_node_name(name)
        self._bus, self.name, self.namespace = bus, name, wire.validate_namespace(namespace)
        self.node_id = bus._next_id()
        self.token_key = wire.node_token(
            bus.domain_id, bus.zid, self.node_id, self.namespace, name, bus.enclave
        )
        self._token = bus._session.liveliness().declare_token(self.token_key)
        self._pubs: list[_ZenohPublisher] = []
        self._subs: list[_ZenohSubscription] = []
        self.alive = True

    def create_publisher(
        self, topic: str, msg_type: str, qos: QoS = QOS_LOCKSTEP
    ) -> _ZenohPublisher:
        pub = _ZenohPublisher(self, wire.qualify_topic(topic, self.namespace), msg_type, qos)
        self._pubs.append(pub)
        return pub

    def create_subscription(
        self,
        topic: str,
        msg_type: str,
        callback: Callable[[Any], None],
        qos: QoS = QOS_LOCKSTEP,
        raw: bool = False,
    ) -> _ZenohSubscription:
        sub = _ZenohSubscription(
            self, wire.qualify_topic(topic, self.namespace), msg_type, callback, qos, raw
        )
        self._subs.append(sub)
        return sub

    def destroy(self) -> None:
        if not self.alive:
            return
        self.alive = False
        for ent in [*self._pubs, *self._subs]:
            ent.destroy()
        self._pubs.clear()
        self._subs.clear()
        self._token.undeclare()
        self._bus._nodes.pop((self.namespace, self.name), None)


class ZenohBus(Bus):
    """A Zenoh session on one ROS domain, in the rmw_zenoh wire format.

    Parameters
    ----------
    domain_id : ROS domain; None -> ``ROS_DOMAIN_ID`` -> 0
    router : router endpoint to connect to (default ``tcp/127.0.0.1:7447``)
    mode : "client" (default) or "peer" (also listens on loopback, talks p2p)
    listen : explicit listen endpoints (overrides the mode's default)
    express : send every sample at once instead of letting Zenoh batch (lower latency, lower
    throughput)
    enclave : SROS enclave written in tokens (rcl's default is ``/``)
    extra_json5 : further Zenoh config inserts, ``{"key/path": "<json5 value>"}``
    config_file : JSON5 Zenoh config with TLS / user-password settings (docs/security.md)
    router_handle : an embedded router to close together with this bus
    intra_process : deliver samples between this bus's own nodes without Zenoh (a composed
        layout's container; see the module docstring)
    """

    backend = "zenoh"

    def __init__(
        self,
        domain_id: int | None = None,
        router: str | None = None,
        mode: str = "client",
        listen: Iterable[str] | None = None,
        express: bool = False,
        enclave: str = "/",
        extra_json5: dict[str, str] | None = None,
        router_handle: RouterHandle | None = None,
        config_file: str | None = None,
        intra_process: bool = False,
    ) -> None:
        self.domain_id = resolve_domain_id(domain_id)
        self.intra_process = bool(intra_process)
        #: topic -> this bus's subscriptions on it (only with intra_process)
        self._local_subs: dict[str, list[_ZenohSubscription]] = {}
        #: (key, QoS) -> the one Zenoh subscriber for remote samples (only with intra_process)
        self._feeds: dict[tuple[str, QoS], _RemoteFeed] = {}
        self.router = router or DEFAULT_ROUTER
        self.mode, self.express, self.enclave = mode, express, enclave
        conf = session_config(mode, [self.router], listen, extra_json5, config_file)
        try:
            self._session = zenoh.open(conf)
        except Exception as exc:  # zenoh.ZError
            raise ConnectionError(
                f"cannot open a Zenoh {mode} session to router {self.router}: {exc}"
            ) from exc
        self.zid = str(self._session.zid())
        self._router_handle = router_handle
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._ids = itertools.count(
            0
        )  # node and entity ids share one counter per context, as in rmw_zenoh
        self._nodes: dict[tuple[str, str], _ZenohNode] = {}
        self._graph_lock = threading.Lock()
        #: token key -> parsed token, kept by the liveliness subscriber
        self._graph: dict[str, wire.Entity] = {}
        #: token keys withdrawn since the session opened (their late copies are ignored)
        self._gone: set[str] = set()
        self._watchers: list[NodeCallback] = []
        self._closed = False
        self._lv_sub = self._session.liveliness().declare_subscriber(
            wire.liveliness_selector(self.domain_id), self._on_token, history=True
        )

    # ------------------------------------------------------------------ nodes
    def _next_id(self) -> int:
        return next(self._ids)

    def create_node(self, name: str, namespace: str = "/") -> _ZenohNode:
        key = (wire.validate_namespace(namespace), name)
        if key in self._nodes:
            raise ValueError(f"a node named {wire.node_fqn(*key)} already exists on this bus")
        node = _ZenohNode(self, name, namespace)
        self._nodes[key] = node
        return node

    def node_names(self) -> list[str]:
        """Nodes of this bus (not the whole graph: see :meth:`graph`)."""
        return sorted(n.fqn for n in self._nodes.values())

    @property
    def router_handle(self) -> RouterHandle | None:
        """The router embedded for this bus (closed with it), or None when it uses an existing
        one.
        """
        return self._router_handle

    # ------------------------------------------------------------------ delivery
    def _feed(self, key: str, qos: QoS) -> _RemoteFeed:
        """The bus's remote feed of ``key`` with ``qos``, declared on first use."""
        feed = self._feeds.get((key, qos))
        if feed is None:
            feed = self._feeds[(key, qos)] = _RemoteFeed(self, key, qos)
        return feed

    def _deliver_local(
        self, subs: list[_ZenohSubscription], msg_type: str, data: bytes, att: bytes
    ) -> None:
        """Queue a sample for this bus's own subscriptions of ``msg_type`` (intra-process)."""
        now = time.time_ns()
        put = self._queue.put
        for sub in subs:
            if sub.msg_type == msg_type:  # another type is another Zenoh key: not delivered
                put((sub._dispatch, (data, att, now)))

    def spin_once(self, timeout_s: float | None = 0.0) -> int:
        """Run queued callbacks on this thread; wait up to ``timeout_s`` (None: forever) for the
        first.

        Only what is queued when the first item is taken is delivered, so a
        steady stream cannot keep this call from returning.
        """
        q = self._queue
        try:
            if timeout_s is None:
                item = q.get()
            elif timeout_s > 0:
                item = q.get(timeout=timeout_s)
            else:
                item = q.get_nowait()
        except queue.Empty:
            return 0
        n = 0
        pending = q.qsize()
        while True:
            fn, args = item
            if fn(*args) is not False:
                n += 1
            if pending <= 0:
                return n
            pending -= 1
            try:
                item = q.get_nowait()
            except queue.Empty:
                return n

    # ------------------------------------------------------------------ graph
    def _on_token(self, sample) -> None:  # Zenoh thread
        key = str(sample.key_expr)
        try:
            ent = wire.parse_token(key)
        except ValueError:
            return  # not ours to understand (e.g. a service of another RMW version)
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._graph_lock:
            # a token key names one entity of one session and never comes back once withdrawn:
            # a late copy of it (the subscriber's history reply racing the live samples) is
            # stale, and a second copy of a live one is no news
            if alive and (key in self._gone or key in self._graph):
                return
            if not alive:
                self._gone.add(key)
                if self._graph.pop(key, None) is None:
                    return
            else:
                self._graph[key] = ent
            watchers = list(self._watchers) if ent.kind == wire.NODE else []
        for w in watchers:
            self._queue.put((w, ("up" if alive else "down", ent.node_fqn)))

    def _cached_tokens(self) -> list[wire.Entity]:
        with self._graph_lock:
            return list(self._graph.values())

    def graph(self, query: bool = False, timeout_s: float = 2.0) -> ZenohGraph:
        """The domain's graph, from rmw_zenoh liveliness tokens (every process of the domain).

        Parameters
        ----------
        query : bool
            False: the cache kept by the liveliness subscriber (cheap, live;
            right after construction it may still lack the history).
            True: a ``liveliness().get`` round trip to the router, merged with
            the cache.  A get from a client occasionally comes back empty at
            once (seen with zenoh 1.10.2, ~1 in 3 first queries after a data
            burst), so it is repeated while it lacks this session's own
            tokens or finds nothing at all.
        timeout_s : float
            Bound of the ``query=True`` round trips.

        Returns
        -------
        ZenohGraph
            Nodes, publishers and subscriptions (services and clients are
            left out); ``.tokens`` holds the parsed tokens.
        """
        with self._graph_lock:
            cache = dict(self._graph)
        if not query:
            return ZenohGraph.from_tokens(cache.values())
        own = self._own_tokens()
        ents: dict[str, wire.Entity] = {}
        deadline = time.monotonic() + timeout_s
        # until the deadline, not a fixed number of tries: on a busy machine five empty replies
        # in a row came back within 0.3 s (a `maglev topic list` then printed nothing)
        for attempt in itertools.count():
            ents = {}
            remaining = max(0.05, deadline - time.monotonic())
            for reply in self._session.liveliness().get(
                wire.liveliness_selector(self.domain_id), timeout=remaining
            ):
                ok = reply.ok
                if ok is None:
                    continue
                key = str(ok.key_expr)
                try:
                    ents[key] = wire.parse_token(key)
                except ValueError:
                    continue
            if ents and own <= ents.keys() or time.monotonic() > deadline:
                break
            time.sleep(min(0.02 * (attempt + 1), 0.1))
        with self._graph_lock:
            cache = dict(self._graph)
        return ZenohGraph.from_tokens({**cache, **ents}.values())

    def _own_tokens(self) -> set[str]:
        out = set()
        for node in list(self._nodes.values()):
            out.add(node.token_key)
            out.update(e.token_key for e in [*node._pubs, *node._subs])
        return out

    def watch_nodes(self, callback: NodeCallback) -> None:
        """Call ``callback(event, node_fqn)`` with event ``"up"``/``"down"`` from
        :meth:`spin_once`.

        A node's token disappears when the node is destroyed, its session closes,
        or its process dies (the router sees the TCP connection drop).  Nodes
        already in the cache are reported ``"up"`` at once.
        """
        with self._graph_lock:
            self._watchers.append(callback)
            present = sorted({e.node_fqn for e in self._graph.values() if e.kind == wire.NODE})
        for fqn in present:
            self._queue.put((callback, ("up", fqn)))

    def wait_for_graph(self, predicate: Callable[[ZenohGraph], bool], timeout_s: float) -> bool:
        """Poll the cached graph until ``predicate(graph)`` holds; False on timeout."""
        return super().wait_for_graph(predicate, timeout_s)

    # ------------------------------------------------------------------ connectivity
    def connected(self) -> bool:
        """Client mode: True while the session has at least one router; peer mode: True while open.

        A client whose router is gone (closed, or its process killed: the TCP
        connection drops) gets no samples and no graph updates any more; this
        turns False as soon as Zenoh has noticed (at once for a closed router,
        within its lease for a silent one).  False after :meth:`close`.
        """
        if self._closed:
            return False
        if self.mode != "client":
            return True
        try:
            return any(True for _ in self._session.info.routers_zid())
        except Exception:  # zenoh.ZError: the session is closing underneath us
            return False

    # ------------------------------------------------------------------ lifecycle
    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for node in list(self._nodes.values()):
            node.destroy()
        try:
            self._lv_sub.undeclare()
        finally:
            self._session.close()
            if self._router_handle is not None:
                self._router_handle.close()
