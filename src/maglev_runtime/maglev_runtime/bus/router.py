"""Connect-or-embed a Zenoh router.

ROS 2 nodes on rmw_zenoh find each other through a router at
``tcp/localhost:7447`` (``ros2 run rmw_zenoh_cpp rmw_zenohd``).  Our sim clock
calls :func:`ensure_router`: if something already listens on the endpoint (a
``rmw_zenohd``, or another run's embedded router) it is used as is; otherwise a
Zenoh session in ``mode: "router"`` is opened in this process, listening only
there.  The router runs on Zenoh's own (Rust) threads, so it keeps routing
while the Python thread computes.

Every :class:`~maglev_runtime.bus.zenoh_backend.ZenohBus` connects to the router in
**client** mode: that works with ``rmw_zenohd`` (which does not forward between
two peers) and with the embedded router alike, and a client opens no
listening socket of its own.
"""

from __future__ import annotations

import ipaddress
import json
import socket
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import zenoh

if TYPE_CHECKING:
    import zenoh

#: rmw_zenoh's router endpoint, restricted to loopback (network rule)
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"


def parse_tcp_endpoint(endpoint: str) -> tuple[str, int]:
    """``tcp/HOST:PORT`` or ``tls/HOST:PORT`` -> (host, port); IPv6 hosts in brackets.  ValueError
    otherwise.
    """
    if not isinstance(endpoint, str) or not endpoint.startswith(("tcp/", "tls/")):
        raise ValueError(
            "zenoh router endpoint must look like tcp/HOST:PORT (or tls/HOST:PORT), got "
            f"{endpoint!r}"
        )
    rest = endpoint[4:].split("#", 1)[0]
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit() or not host:
        raise ValueError(f"zenoh router endpoint must look like tcp/HOST:PORT, got {endpoint!r}")
    p = int(port)
    if not 1 <= p <= 65535:
        raise ValueError(
            f"zenoh router endpoint port must be in [1, 65535], got {p} in {endpoint!r}"
        )
    return host.strip("[]"), p


def is_listening(endpoint: str, timeout_s: float = 0.3) -> bool:
    """True if a TCP connection to the endpoint succeeds (something listens there)."""
    host, port = parse_tcp_endpoint(endpoint)
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def is_loopback_host(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def load_config_file(path: str | None) -> zenoh.Config:
    """A Zenoh config from a JSON5 file (TLS, user/password, access control; see
    docs/security.md), or an empty one.  ValueError naming the file when it cannot be read.
    """
    if path is None:
        return zenoh.Config()
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh.ZError: missing file, bad JSON5, unknown key
        raise ValueError(
            f"--zenoh-config {path}: not a usable Zenoh configuration ({exc})"
        ) from None


def router_config(
    endpoint: str, extra_json5: dict[str, str] | None = None, config_file: str | None = None
) -> zenoh.Config:
    """Zenoh config of an embedded router: listens on ``endpoint`` only, multicast scouting off.

    Gossip scouting stays on (rmw_zenohd's default) so that peers, if any
    connect, learn each other's locators; clients do not need it.
    """
    parse_tcp_endpoint(endpoint)
    # the file brings TLS and authentication; where the router listens is always ours to say
    conf = load_config_file(config_file) if config_file is not None else zenoh.Config()
    conf.insert_json5("mode", '"router"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("connect/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "true")
    for key, value in (extra_json5 or {}).items():
        conf.insert_json5(key, value)
    return conf


@dataclass
class RouterHandle:
    """An embedded router; keep it referenced for as long as the graph must live."""

    endpoint: str
    session: Any = field(repr=False)

    def close(self) -> None:
        if self.session is not None and not self.session.is_closed():
            self.session.close()
        self.session = None

    def __enter__(self) -> "RouterHandle":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_router(endpoint: str = DEFAULT_ROUTER, config_file: str | None = None) -> RouterHandle:
    """Open an embedded router on ``endpoint`` (raises if the port is taken)."""
    host, _port = parse_tcp_endpoint(endpoint)
    if not is_loopback_host(host) and not endpoint.startswith("tls/"):
        # only on request: the user gave this endpoint; say so, it is reachable from the network
        print(
            f"maglev: warning: the embedded Zenoh router listens on {endpoint}, which is not "
            "loopback, without TLS: use a tls/ endpoint with mutual TLS and user/password "
            "authentication (docs/security.md)",
            file=sys.stderr,
        )
    return RouterHandle(endpoint, zenoh.open(router_config(endpoint, config_file=config_file)))


def ensure_router(
    endpoint: str = DEFAULT_ROUTER, config_file: str | None = None
) -> RouterHandle | None:
    """Use the router listening on ``endpoint``, or embed one there.

    Returns None when a router was already running (nothing to close), else the
    handle of the embedded router.  Two processes racing for the port is
    resolved by re-probing: the loser uses the winner's router.
    """
    if is_listening(endpoint):
        return None
    try:
        return open_router(endpoint, config_file)
    except Exception:  # zenoh.ZError: address in use (lost a race) or similar
        if is_listening(endpoint):
            return None
        raise
