"""A live Foxglove WebSocket bridge onto the run's bus, in the role of ROS 2's foxglove_bridge.

It follows the domain's graph (liveliness tokens: :meth:`Bus.graph`, :meth:`Bus.watch_nodes`,
so topics that appear later are picked up), advertises every published topic as a Foxglove
channel with its ``ros2msg`` schema and ``cdr`` encoding, subscribes on the bus only to what a
client subscribed to (as foxglove_bridge does), and passes the CDR bytes through unchanged.  It
adds one derived channel, ``/maglev/scene`` (``foxglove.SceneUpdate``), drawn by
:func:`maglev_app.foxglove.scene.build_scene` at a viewing rate of sim time.

Threads, and why the run never waits for a viewer:

- **bus** (ours): owns the bus (every bus call happens here); spins it, follows the graph,
  applies subscribe/unsubscribe requests.  Its callbacks only append to bounded queues
  (:class:`~maglev_app.foxglove.relay.Mailbox`: per topic, drop-oldest, counted) and never wait,
  so the bridge drains Zenoh as fast as samples arrive whatever the clients do; Zenoh's own
  receive thread only appends to the bus's FIFO.
- **relay** (ours): takes everything queued and logs it on the SDK channels (``channel.log``),
  plus the sim time (``broadcast_time``) at the scene rate.
- **scene** (ours): builds a SceneUpdate from the latest complete scene frame (older unbuilt
  frames are replaced, counted), at most ``scene_max_wall_hz`` times per second of wall time.
- **SDK** (foxglove-sdk's Rust runtime): the WebSocket server.  ``channel.log`` is a
  non-blocking ``try_send`` into each subscribed client's bounded outbox
  (``message_backlog_size``, default 1024 messages); when a client does not read, the oldest
  queued data messages are dropped, and when its control queue overflows the client is
  disconnected.  A slow client therefore loses messages (and may be dropped); nothing upstream
  waits for it.  The listener callbacks (subscribe/unsubscribe) only queue a request for the
  bus thread.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import foxglove
import numpy as np
from foxglove.websocket import Capability

from maglev_app.foxglove.relay import FrameAssembler, Mailbox
from maglev_app.foxglove.scene import (
    DEFAULT_SCALE,
    SCENE_TOPICS,
    SceneFrame,
    build_scene,
    frame_from_cdr,
)
from maglev_app.foxglove.scene_msgs import SCENE_TOPIC, SceneUpdateChannel, scene_update
from maglev_app.foxglove.sources import SceneModel
from maglev_guideway.state import GuidewayState
from maglev_interfaces.msgs import msgdef, typestore
from maglev_runtime.bus.base import Bus
from maglev_runtime.bus.router import DEFAULT_ROUTER
from maglev_runtime.bus.zenoh_backend import ZenohBus
from maglev_runtime.recording.recorder import is_stamped_first, stamp_ns_from_cdr

log = logging.getLogger("maglev_app.foxglove")

#: the bridge's node on the bus (as foxglove_bridge's node is ``foxglove_bridge``)
NODE_NAME = "maglev_foxglove_bridge"


class PortInUse(RuntimeError):
    """The WebSocket port is taken."""

    def __init__(self, host: str, port: int, detail: str) -> None:
        super().__init__(
            f"cannot listen on {host}:{port}: the port is already in use (another maglev "
            f"foxglove or foxglove_bridge?); choose another with --port ({detail})"
        )
        self.host, self.port = host, port


@dataclass
class BridgeOptions:
    """What :class:`FoxgloveBridge` listens on, connects to and how it paces itself."""

    host: str = "127.0.0.1"
    port: int = 8765
    domain_id: int | None = None
    router: str = DEFAULT_ROUTER
    zenoh_config: str | None = None
    #: scene frames per second of sim time
    scene_rate_hz: float = 30.0
    #: scene builds per second of wall time at most (a replay with --fast; bounds its CPU)
    scene_max_wall_hz: float = 60.0
    #: vertical exaggeration of the scene
    scale: float = DEFAULT_SCALE
    #: per-topic queue between the bus and the relay thread [messages]
    queue_depth: int = 256
    #: the SDK's per-client outbox [messages] (None: its default, 1024)
    message_backlog: int | None = None
    #: how long the bus and relay threads let messages gather before handling them [s]
    batch_s: float = 0.01
    #: graph re-scan period [s] (node up/down events trigger one at once)
    graph_poll_s: float = 1.0
    #: period of the drop report in the log [s]
    report_s: float = 10.0
    name: str = "maglev"


@dataclass
class BridgeStats:
    """Counters of a running bridge (copies; see :meth:`FoxgloveBridge.stats`)."""

    advertised: list[str] = field(default_factory=list)
    bus_subscriptions: list[str] = field(default_factory=list)
    received: dict[str, int] = field(default_factory=dict)
    forwarded: dict[str, int] = field(default_factory=dict)
    dropped: dict[str, int] = field(default_factory=dict)
    scene_published: int = 0
    scene_dropped: int = 0
    scene_errors: int = 0
    connected: bool = False
    #: latency from the publisher's put to the bridge's Zenoh callback [ms]: max and mean
    latency_ms_max: float = 0.0
    latency_ms_mean: float = 0.0
    #: samples the bus did not deliver to the bridge (sequence-number gaps, zenoh), e.g. while
    #: the bridge was stopped: the middleware dropped them for this subscriber
    lost_on_bus: int = 0


class _Listener:
    """foxglove ServerListener: runs on the SDK's threads, so it only queues requests."""

    def __init__(self, post: Callable[[tuple], None]) -> None:
        self._post = post

    def on_subscribe(self, client, channel) -> None:
        self._post(("sub", client.id, channel.topic))

    def on_unsubscribe(self, client, channel) -> None:
        self._post(("unsub", client.id, channel.topic))


class FoxgloveBridge:
    """The bridge: a Foxglove WebSocket server fed from the bus (see the module docstring).

    Parameters
    ----------
    options : where to listen and connect, and the pacing
    scene : the vehicle the scene draws (None: no ``/maglev/scene`` channel)
    bus_factory : opens the bus (default: a Zenoh client of ``options.router``; it never embeds
        a router, so the run's router stays the run's); raises ConnectionError while no router
        is reachable, and is retried
    """

    def __init__(
        self,
        options: BridgeOptions,
        scene: SceneModel | None = None,
        bus_factory: Callable[[], Bus] | None = None,
    ) -> None:
        self.options = options
        self.scene_model = scene
        self._bus_factory = bus_factory or self._zenoh_bus
        self._stop = threading.Event()
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self._mailbox = Mailbox(options.queue_depth)
        self._assembler = FrameAssembler(SCENE_TOPICS, options.scene_rate_hz)
        self._scene_frames: deque = deque(maxlen=1)
        self._scene_ready = threading.Event()
        self._lock = threading.Lock()  # guards the counters and the channel table below
        self._channels: dict[str, foxglove.Channel] = {}
        self._types: dict[str, str] = {}
        self._received: dict[str, int] = {}
        self._forwarded: dict[str, int] = {}
        self._scene_published = 0
        self._scene_dropped = 0
        self._scene_errors = 0
        self._connected = False
        #: bus-thread state: topic -> subscription, offered QoS, ids of the clients subscribed
        self._bus_subs: dict[str, Any] = {}
        self._qos: dict[str, Any] = {}
        self._wanted: dict[str, set[int]] = {}
        self._type_warned: set[str] = set()
        #: [max, sum, count] of the publisher -> bridge latency [ns]
        self._latency = [0, 0, 0]
        self._lost_gone = 0  # lost samples of subscriptions destroyed since
        self._node = None
        self._threads: list[threading.Thread] = []
        self._ctx = foxglove.Context()
        self._server = None
        self._scene_channel = None
        self.bus: Bus | None = None
        self.port: int | None = None
        #: set when the bus thread died of an error (the bridge then stops)
        self.failed = False
        self.last_t_ns = 0

    # ------------------------------------------------------------------ lifecycle
    def _zenoh_bus(self) -> Bus:
        o = self.options
        return ZenohBus(domain_id=o.domain_id, router=o.router, config_file=o.zenoh_config)

    def start(self) -> "FoxgloveBridge":
        """Open the WebSocket server (PortInUse if the port is taken) and start the threads."""
        o = self.options
        try:
            self._server = foxglove.start_server(
                name=o.name,
                host=o.host,
                port=o.port,
                capabilities=[Capability.Time],
                server_listener=_Listener(self._requests.put),
                supported_encodings=["cdr"],
                context=self._ctx,
                message_backlog_size=o.message_backlog,
            )
        except RuntimeError as exc:
            if "bind" in str(exc).lower() or "in use" in str(exc).lower():
                raise PortInUse(o.host, o.port, str(exc)) from None
            raise
        self.port = self._server.port
        if self.scene_model is not None:
            self._scene_channel = SceneUpdateChannel(SCENE_TOPIC, context=self._ctx)
        for name, fn in (("bus", self._bus_loop), ("relay", self._relay_loop)):
            self._spawn(name, fn)
        if self.scene_model is not None:
            self._spawn("scene", self._scene_loop)
        return self

    def _spawn(self, name: str, fn) -> None:
        t = threading.Thread(target=fn, name=f"foxglove-{name}", daemon=True)
        t.start()
        self._threads.append(t)

    def stop(self) -> None:
        """Stop the threads, leave the bus and close the server (idempotent)."""
        self._stop.set()
        self._mailbox.notify()
        self._scene_ready.set()
        for t in self._threads:
            t.join(timeout=5.0)
        self._threads.clear()
        if self._server is not None:
            self._server.stop()
            self._server = None

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until :meth:`stop` (True) or ``timeout_s`` (False)."""
        return self._stop.wait(timeout_s)

    def __enter__(self) -> "FoxgloveBridge":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stats(self) -> BridgeStats:
        with self._lock:
            return BridgeStats(
                advertised=sorted(self._channels),
                bus_subscriptions=sorted(self._bus_subs),
                received=dict(self._received),
                forwarded=dict(self._forwarded),
                dropped={str(k): v for k, v in self._mailbox.dropped.items()},
                scene_published=self._scene_published,
                scene_dropped=self._scene_dropped + self._assembler.dropped,
                scene_errors=self._scene_errors,
                connected=self._connected,
                latency_ms_max=self._latency[0] / 1e6,
                latency_ms_mean=self._latency[1] / max(1, self._latency[2]) / 1e6,
                lost_on_bus=self._lost_gone
                + sum(int(getattr(sub, "lost", 0)) for sub in list(self._bus_subs.values())),
            )

    # ------------------------------------------------------------------ bus thread
    def _open_bus(self) -> Bus | None:
        """The bus, retried every 0.5 s while no router is reachable (None once stopped)."""
        warned = False
        while not self._stop.is_set():
            try:
                return self._bus_factory()
            except ConnectionError as exc:
                if not warned:
                    log.info("waiting for a Zenoh router at %s (%s)", self.options.router, exc)
                    warned = True
                self._stop.wait(0.5)
        return None

    def _bus_loop(self) -> None:
        try:
            bus = self._open_bus()
            if bus is None:
                return
            self.bus = bus
            self._run_bus(bus)
        except Exception:  # noqa: BLE001 - a dead bus thread must be loud, not silent
            log.exception("the bridge's bus thread failed")
            self.failed = True
            self._stop.set()
        finally:
            if self.bus is not None:
                self.bus.close()

    def _run_bus(self, bus: Bus) -> None:
        self._node = bus.create_node(NODE_NAME)
        dirty = [True]
        bus.watch_nodes(lambda _ev, _fqn: dirty.__setitem__(0, True))
        next_scan = next_report = 0.0
        last_dropped: dict = {}
        while not self._stop.is_set():
            self._apply_requests()
            now = time.monotonic()
            if dirty[0] or now >= next_scan:
                dirty[0] = False
                next_scan = now + self.options.graph_poll_s
                self._advertise(bus)
                self._reconcile()
                with self._lock:
                    self._connected = bus.connected()
            if bus.spin_once(0.05):
                self._mailbox.notify()
                # let a batch gather: one wake-up per batch, not per sample, on both threads
                self._stop.wait(self.options.batch_s)
            if now >= next_report:
                next_report = now + self.options.report_s
                last_dropped = self._report_drops(last_dropped)

    def _advertise(self, bus: Bus) -> None:
        """A channel for every published topic of the graph with one known type."""
        g = bus.graph()
        for topic in g.topics():
            pubs = g.publishers(topic)
            types = sorted({e.msg_type for e in pubs})
            if not pubs or len(types) != 1 or types[0] not in typestore().types:
                continue
            msg_type = types[0]
            known = self._types.get(topic)
            if known == msg_type:
                continue
            if known is not None:
                if topic not in self._type_warned:
                    self._type_warned.add(topic)
                    log.warning(
                        "topic %s is now %s, advertised as %s: not re-advertised",
                        topic,
                        msg_type,
                        known,
                    )
                continue
            schema = foxglove.Schema(
                name=msg_type, encoding="ros2msg", data=msgdef(msg_type).encode()
            )
            ch = foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self._ctx)
            with self._lock:
                self._channels[topic] = ch
                self._types[topic] = msg_type
            self._qos[topic] = pubs[0].qos

    def _apply_requests(self) -> None:
        changed = False
        while True:
            try:
                kind, client, topic = self._requests.get_nowait()
            except queue.Empty:
                break
            ids = self._wanted.setdefault(topic, set())
            (ids.add if kind == "sub" else ids.discard)(client)
            changed = True
        if changed:
            self._reconcile()

    def _needed(self) -> set[str]:
        """Bus topics wanted now: those a client subscribed to, and the scene's inputs while a
        client watches the scene.
        """
        need = {t for t, ids in self._wanted.items() if ids and t in self._types}
        if self._wanted.get(SCENE_TOPIC):
            need |= {t for t in SCENE_TOPICS if t in self._types}
        return need

    def _reconcile(self) -> None:
        """Create and destroy bus subscriptions to match :meth:`_needed`."""
        need = self._needed()
        for topic in sorted(set(self._bus_subs) - need):
            sub = self._bus_subs.pop(topic)
            self._lost_gone += int(getattr(sub, "lost", 0))
            sub.destroy()
            self._mailbox.discard(topic)
        for topic in sorted(need - set(self._bus_subs)):
            msg_type = self._types[topic]
            holder: list = []
            sub = self._node.create_subscription(
                topic,
                msg_type,
                self._callback(topic, msg_type, holder),
                qos=self._qos[topic],
                raw=True,
            )
            holder.append(sub)
            self._bus_subs[topic] = sub
            log.info("subscribed to %s [%s]", topic, msg_type)

    def _callback(self, topic: str, msg_type: str, holder: list):
        """The raw subscription callback of ``topic``: stamp, bounded append, no waiting.

        ``holder[0]`` is the subscription: where the backend tells a sample's publication and
        arrival times (zenoh: ``last_info``), the latency from the publisher's ``put`` to the
        arrival here is kept (:attr:`BridgeStats.latency_ms_max`) — it would grow if the bridge
        fell behind the bus, so it shows that it does not.
        """
        stamped = is_stamped_first(msg_type)
        scene_input = topic in SCENE_TOPICS
        put, received = self._mailbox.put, self._received
        wanted, lat = self._wanted, self._latency

        def on_cdr(data: bytes) -> None:
            info = getattr(holder[0], "last_info", None) if holder else None
            if info is not None and info.source_timestamp_ns:
                d = info.received_ns - info.source_timestamp_ns
                lat[0] = max(lat[0], d)
                lat[1] += d
                lat[2] += 1
            t = stamp_ns_from_cdr(data) if stamped else self.last_t_ns
            if t > self.last_t_ns or t < self.last_t_ns - 1_000_000_000:
                self.last_t_ns = t
            received[topic] = received.get(topic, 0) + 1
            if wanted.get(topic):
                put(topic, (t, data))
            if scene_input and self._scene_channel is not None and wanted.get(SCENE_TOPIC):
                frame = self._assembler.add(topic, t, data)
                if frame is not None:
                    if self._scene_frames:
                        self._scene_dropped += 1
                    self._scene_frames.append(frame)
                    self._scene_ready.set()

        return on_cdr

    def _report_drops(self, last: dict) -> dict:
        now = dict(self._mailbox.dropped)
        for topic, n in sorted(now.items()):
            new = n - last.get(topic, 0)
            if new > 0:
                log.warning(
                    "dropped %d message(s) of %s in the bridge's queue (the WebSocket side fell "
                    "behind; the run is not slowed)",
                    new,
                    topic,
                )
        return now

    # ------------------------------------------------------------------ relay thread
    def _relay_loop(self) -> None:
        period_ns = int(1e9 / self.options.scene_rate_hz)
        last_time = -(1 << 62)
        while not self._stop.is_set():
            items = self._mailbox.take_all(0.1)
            if not items:
                continue
            self._stop.wait(self.options.batch_s)
            items += self._mailbox.take_all(0.0)
            t_max = last_time
            counts: dict[str, int] = {}
            with self._lock:
                channels = dict(self._channels)
            for topic, (t, data) in items:
                ch = channels.get(topic)
                if ch is None:
                    continue
                ch.log(data, log_time=t)
                counts[topic] = counts.get(topic, 0) + 1
                t_max = max(t_max, t)
            with self._lock:
                for topic, n in counts.items():
                    self._forwarded[topic] = self._forwarded.get(topic, 0) + n
            if t_max >= last_time + period_ns or t_max < last_time:
                last_time = t_max
                server = self._server
                if server is not None:
                    server.broadcast_time(t_max)

    # ------------------------------------------------------------------ scene thread
    def _warm_up(self) -> None:
        """Build one scene of a vehicle at rest before any data, so that the compiled rail
        kernel and the SDK's message classes are loaded before the first real frame.
        """
        geom = self.scene_model.geometry
        rail = GuidewayState(np.arange(2), 25.0, 4, np.zeros((2, 5, 4)))
        n = len(geom.half_magnet_names)
        q = np.zeros(int(geom.carbody_dofs.max()) + 1)
        rest = SceneFrame(0, rail, 10.0, 0.0, q, np.full(n, geom.s_des_m))
        scene_update(build_scene(geom, rest, self.options.scale), 0).encode()

    def _scene_loop(self) -> None:
        self._warm_up()
        geom = self.scene_model.geometry
        min_dt = 1.0 / self.options.scene_max_wall_hz
        last = 0.0
        warned = False
        while not self._stop.is_set():
            if not self._scene_ready.wait(0.2):
                continue
            self._scene_ready.clear()
            wait = last + min_dt - time.monotonic()
            if wait > 0:
                self._stop.wait(wait)
            try:
                t_ns, msgs = self._scene_frames.popleft()
            except IndexError:
                continue
            last = time.monotonic()
            try:
                frame = frame_from_cdr(msgs, geometry=self.scene_model.rail_geometry)
                update = scene_update(build_scene(geom, frame, self.options.scale), t_ns)
            except ValueError as exc:
                with self._lock:
                    self._scene_errors += 1
                if not warned:
                    log.warning("cannot draw the scene: %s", exc)
                    warned = True
                continue
            self._scene_channel.log(update, log_time=t_ns)
            with self._lock:
                self._scene_published += 1
