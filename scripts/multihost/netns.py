"""Hosts on one machine: one Linux network namespace per host, joined by a bridge in a switch
namespace of its own, addresses from a private /24 that exists only inside them.

Nothing is configured in the namespace the script runs in: the veth pairs are created there and
moved at once, so the only trace outside the namespaces is their names under ``ip netns list``,
which :meth:`Net.destroy` removes again (and with them every link and address).
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass, field

#: the demo's private /24 (it exists only inside the namespaces this script creates)
SUBNET = "10.77.0"
FIRST_HOST = 10


class NetnsError(RuntimeError):
    """Namespaces cannot be created here (not root, no ``ip``, no netns support)."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


def namespaces() -> list[str]:
    """``ip netns list`` as names (empty when ``ip`` is missing)."""
    try:
        out = _ip("netns", "list", check=False).stdout
    except FileNotFoundError:
        return []
    return sorted(line.split()[0] for line in out.splitlines() if line.strip())


def prefix(tag: str) -> str:
    """The name prefix of every namespace a demo with ``tag`` creates."""
    return f"mg{tag}-"


def left_behind(tag: str) -> list[str]:
    """The namespaces of the demo with ``tag`` that still exist (after its clean-up: none)."""
    return [ns for ns in namespaces() if ns.startswith(prefix(tag))]


def check_allowed() -> None:
    """NetnsError with the reason unless this process can create network namespaces."""
    if os.geteuid() != 0:
        raise NetnsError("network namespaces need root (run as root, or skip the demo)")
    probe = f"mgprobe{os.getpid()}"
    try:
        r = _ip("netns", "add", probe, check=False)
    except FileNotFoundError:
        raise NetnsError("the 'ip' command (iproute2) is not installed") from None
    if r.returncode != 0:
        raise NetnsError(f"'ip netns add' failed: {r.stderr.strip()}")
    _ip("netns", "del", probe, check=False)


@dataclass
class Host:
    name: str
    ns: str
    ip: str
    switch_port: str  # the veth end in the switch namespace (its link goes down in a partition)


@dataclass
class Net:
    """The demo's hosts; ``destroy`` removes every namespace created so far."""

    tag: str
    switch_ns: str
    hosts: dict[str, Host] = field(default_factory=dict)
    created: list[str] = field(default_factory=list)

    def exec(self, host: str, cmd: list[str]) -> list[str]:
        """``cmd`` run inside ``host``'s namespace."""
        return ["ip", "netns", "exec", self.hosts[host].ns, *cmd]

    def cut(self, host: str) -> None:
        """Partition ``host``: its switch port goes down (a pulled cable: no packet either way)."""
        _ip("-n", self.switch_ns, "link", "set", self.hosts[host].switch_port, "down")

    def destroy(self) -> None:
        for ns in reversed(self.created):
            _ip("netns", "del", ns, check=False)
        self.created.clear()


def create(tag: str, names: list[str]) -> Net:
    """A switch namespace with a bridge and one host namespace per name, each with ``eth0`` at
    ``SUBNET.(FIRST_HOST + i)/24`` and ``lo`` up.  On failure everything created is removed.
    """
    net = Net(tag, f"{prefix(tag)}switch")
    try:
        _add_ns(net, net.switch_ns)
        _ip("-n", net.switch_ns, "link", "add", "br0", "type", "bridge")
        _ip("-n", net.switch_ns, "link", "set", "br0", "up")
        for i, name in enumerate(names):
            _add_host(net, i, name)
    except BaseException:
        net.destroy()
        raise
    return net


def _add_ns(net: Net, ns: str) -> None:
    _ip("netns", "add", ns)
    net.created.append(ns)
    _ip("-n", ns, "link", "set", "lo", "up")


def _add_host(net: Net, i: int, name: str) -> None:
    ns = f"{prefix(net.tag)}{name}"
    _add_ns(net, ns)
    a, b = f"mg{net.tag}h{i}", f"mg{net.tag}s{i}"  # <= 15 characters
    _ip("link", "add", a, "type", "veth", "peer", "name", b)
    _ip("link", "set", a, "netns", ns)
    _ip("link", "set", b, "netns", net.switch_ns)
    _ip("-n", ns, "link", "set", a, "name", "eth0")
    ip = f"{SUBNET}.{FIRST_HOST + i}"
    _ip("-n", ns, "addr", "add", f"{ip}/24", "dev", "eth0")
    _ip("-n", ns, "link", "set", "eth0", "up")
    _ip("-n", net.switch_ns, "link", "set", b, "master", "br0")
    _ip("-n", net.switch_ns, "link", "set", b, "up")
    net.hosts[name] = Host(name, ns, ip, b)
