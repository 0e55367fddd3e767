"""Two "hosts" on one machine: two Linux network namespaces joined by a veth pair (iproute2).

Used by the multi-host test and for trying a split deployment by hand. Each namespace has only its
loopback and its end of the veth link (a /30 subnet, 10.231.0.1 and 10.231.0.2 by default), so
nothing sent inside them can leave the two namespaces. ROS 2 discovery across the link is unicast:
:func:`host_environment` sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (no multicast; peers on the
same host through loopback) and ``ROS_STATIC_PEERS`` to the other end's address. (``OFF`` would not do:
in Jazzy it disables discovery entirely, static peers included.)

Needs ``ip`` (iproute2) and the privilege to create namespaces (root or ``CAP_SYS_ADMIN`` +
``CAP_NET_ADMIN``); :class:`NetnsError` says which is missing. Command line::

    sudo python -m gaze_nav.tools.netns up      # creates gaze_nav_a, gaze_nav_b and the link
    sudo ip netns exec gaze_nav_a env ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_STATIC_PEERS=10.231.0.2 \\
        ros2 run gaze_nav kobian_bridge
    sudo python -m gaze_nav.tools.netns down    # removes them (the veth pair goes with them)
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

__all__ = ["NetnsError", "TwoHosts", "create", "exec_prefix", "host_environment", "ip_available",
           "link_bytes", "remove", "two_hosts", "wait_until_up"]

#: Default subnet of the link: exactly two host addresses.
DEFAULT_SUBNET = "10.231.0.0/30"
#: Linux limits interface names to 15 characters.
MAX_IFNAME = 15


class NetnsError(RuntimeError):
    """A namespace or link could not be created; the message names the command and its error."""


@dataclass(frozen=True)
class TwoHosts:
    """Two namespaces ``namespaces[i]`` with veth end ``interfaces[i]`` at ``addresses[i]``/``prefix_len``."""

    namespaces: tuple[str, str]
    interfaces: tuple[str, str]
    addresses: tuple[str, str]
    prefix_len: int

    def peer_of(self, side: int) -> str:
        """The other host's address, as seen from host ``side`` (0 or 1)."""
        return self.addresses[1 - side]


def ip_available() -> bool:
    """True when the ``ip`` command (iproute2) is on ``PATH``."""
    return shutil.which("ip") is not None


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    command = ["ip", *args]
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=10.0)
    except FileNotFoundError:
        raise NetnsError("the 'ip' command (iproute2) is not installed") from None
    if check and result.returncode != 0:
        raise NetnsError(f"'{' '.join(command)}' failed: {result.stderr.strip() or result.returncode}")
    return result


def names(prefix: str) -> tuple[tuple[str, str], tuple[str, str]]:
    """Namespace and interface names of ``prefix``: ``(<prefix>_a, <prefix>_b)``, veth names cut to 15
    characters."""
    if not prefix or any(c.isspace() or c == "/" for c in prefix):
        raise ValueError(f"invalid namespace prefix {prefix!r}")
    stem = prefix[: MAX_IFNAME - 2]
    return (f"{prefix}_a", f"{prefix}_b"), (f"{stem}va", f"{stem}vb")


def create(prefix: str = "gaze_nav", subnet: str = DEFAULT_SUBNET) -> TwoHosts:
    """Create namespaces ``<prefix>_a`` and ``<prefix>_b``, loopback up in each, joined by a veth pair
    with the two host addresses of ``subnet``. On any failure what was made is removed and
    :class:`NetnsError` raised."""
    network = ipaddress.ip_network(subnet)
    hosts = list(network.hosts())
    if len(hosts) < 2:
        raise ValueError(f"subnet {subnet} has fewer than two host addresses")
    (ns_a, ns_b), (if_a, if_b) = names(prefix)
    pair = TwoHosts((ns_a, ns_b), (if_a, if_b), (str(hosts[0]), str(hosts[1])), network.prefixlen)
    try:
        _ip("netns", "add", ns_a)
        _ip("netns", "add", ns_b)
        _ip("link", "add", if_a, "netns", ns_a, "type", "veth", "peer", "name", if_b, "netns", ns_b)
        for side in (0, 1):
            ns = pair.namespaces[side]
            _ip("-n", ns, "addr", "add", f"{pair.addresses[side]}/{pair.prefix_len}", "dev", pair.interfaces[side])
            _ip("-n", ns, "link", "set", pair.interfaces[side], "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        wait_until_up(pair)
    except NetnsError:
        remove(pair)
        raise
    return pair


def wait_until_up(pair: TwoHosts, timeout_s: float = 5.0) -> None:
    """Wait until both veth ends are operationally up (carrier on both sides).

    The kernel reports the carrier asynchronously (up to a second after ``link set up``). A DDS
    participant enumerates the host's interfaces once, when it is created: one started before the link
    is up announces only its loopback address and is never discovered from the other host.
    """
    deadline = time.monotonic() + timeout_s
    states: list[str] = []
    while True:
        states = [json.loads(_ip("-n", ns, "-j", "link", "show", "dev", interface).stdout)[0].get("operstate", "")
                  for ns, interface in zip(pair.namespaces, pair.interfaces)]
        if all(state == "UP" for state in states):
            return
        if time.monotonic() > deadline:
            raise NetnsError(f"veth link not up after {timeout_s} s (operstate {states})")
        time.sleep(0.05)


def remove(pair: TwoHosts) -> None:
    """Delete both namespaces (their veth ends go with them). Never raises for what is already gone."""
    for ns in pair.namespaces:
        _ip("netns", "del", ns, check=False)
    for interface in pair.interfaces:  # only left behind if a namespace move failed half-way
        _ip("link", "del", interface, check=False)


@contextmanager
def two_hosts(prefix: str = "gaze_nav", subnet: str = DEFAULT_SUBNET) -> Iterator[TwoHosts]:
    """:func:`create` on entry, :func:`remove` on every exit."""
    pair = create(prefix, subnet)
    try:
        yield pair
    finally:
        remove(pair)


def exec_prefix(namespace: str) -> list[str]:
    """The argv prefix that runs a command inside ``namespace`` (``ip netns exec`` execs it in place)."""
    return ["ip", "netns", "exec", namespace]


def host_environment(pair: TwoHosts, side: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """``base`` (default ``os.environ``) with unicast discovery of the other host: the discovery range
    ``LOCALHOST`` (no multicast) and ``ROS_STATIC_PEERS`` = the peer's address."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_STATIC_PEERS"] = pair.peer_of(side)
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; when set it overrides the static peers
    return env


def link_bytes(pair: TwoHosts, side: int) -> tuple[int, int]:
    """``(rx_bytes, tx_bytes)`` of host ``side``'s veth end."""
    result = _ip("-n", pair.namespaces[side], "-s", "-j", "link", "show", "dev", pair.interfaces[side])
    stats = json.loads(result.stdout)[0]["stats64"]
    return int(stats["rx"]["bytes"]), int(stats["tx"]["bytes"])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gaze_nav.tools.netns up|down [--prefix P] [--subnet S]``."""
    parser = argparse.ArgumentParser(prog="gaze_nav.tools.netns", description=__doc__.split("\n")[0])
    parser.add_argument("action", choices=("up", "down"))
    parser.add_argument("--prefix", default="gaze_nav", help="namespaces <prefix>_a and <prefix>_b")
    parser.add_argument("--subnet", default=DEFAULT_SUBNET, help="subnet of the link (two host addresses)")
    args = parser.parse_args(argv)
    try:
        if args.action == "up":
            pair = create(args.prefix, args.subnet)
            for side in (0, 1):
                print(f"{pair.namespaces[side]}: {pair.interfaces[side]} {pair.addresses[side]}/{pair.prefix_len} "
                      f"(ROS_STATIC_PEERS={pair.peer_of(side)})")
        else:
            (ns_a, ns_b), (if_a, if_b) = names(args.prefix)
            remove(TwoHosts((ns_a, ns_b), (if_a, if_b), ("", ""), 0))
    except NetnsError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
