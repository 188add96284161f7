"""Two "hosts" on one machine: two Linux network namespaces joined by a veth pair, each with its own loopback
and one address on a /24, and a multicast route so that DDS discovery (SPDP multicast) crosses the link as on a
LAN. Needs root (or CAP_NET_ADMIN) and iproute2; `skip_reason()` says why not where they are missing."""
from __future__ import annotations

import os
import shutil
import subprocess
from contextlib import contextmanager
from dataclasses import dataclass


@dataclass(frozen=True)
class Host:
    namespace: str
    address: str

    def command(self, argv: list[str]) -> list[str]:
        """`argv` run inside this host's network namespace (the environment is kept)."""
        return ["ip", "netns", "exec", self.namespace, *argv]


def skip_reason() -> str | None:
    if shutil.which("ip") is None:
        return "iproute2's `ip` is not installed (apt install iproute2)"
    if os.geteuid() != 0:
        return "creating network namespaces needs root (run the test as root, or give it CAP_NET_ADMIN)"
    probe = f"pb_probe_{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], check=False, capture_output=True, text=True)
    if made.returncode != 0:
        return f"`ip netns add` failed here: {made.stderr.strip()} (a container without CAP_SYS_ADMIN?)"
    try:
        veth = subprocess.run(["ip", "-n", probe, "link", "add", "pbprobe0", "type", "veth", "peer", "name",
                               "pbprobe1"], check=False, capture_output=True, text=True)
        if veth.returncode != 0:
            return f"a veth pair cannot be made here: {veth.stderr.strip()} (no veth support in this kernel?)"
    finally:
        subprocess.run(["ip", "netns", "delete", probe], check=False, capture_output=True)
    return None


def _ip(*argv: str) -> None:
    done = subprocess.run(["ip", *argv], check=False, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(argv)}: {done.stderr.strip()}")


@contextmanager
def two_hosts(subnet: str = "10.77.0"):
    """Yields (host_a, host_b); deletes both namespaces (and so the veth pair) on exit."""
    tag = os.getpid() % 100000
    hosts = (Host(f"pb_a_{tag}", f"{subnet}.1"), Host(f"pb_b_{tag}", f"{subnet}.2"))
    links = (f"pbva{tag}", f"pbvb{tag}")  # interface names are at most 15 characters
    made: list[str] = []
    try:
        for host in hosts:
            _ip("netns", "add", host.namespace)
            made.append(host.namespace)
        _ip("link", "add", links[0], "type", "veth", "peer", "name", links[1])
        for host, link in zip(hosts, links):
            _ip("link", "set", link, "netns", host.namespace)
            _ip("-n", host.namespace, "addr", "add", f"{host.address}/24", "dev", link)
            _ip("-n", host.namespace, "link", "set", link, "up", "multicast", "on")
            _ip("-n", host.namespace, "link", "set", "lo", "up")
            _ip("-n", host.namespace, "route", "add", "224.0.0.0/4", "dev", link)
        yield hosts
    finally:
        for namespace in made:
            subprocess.run(["ip", "netns", "delete", namespace], check=False, capture_output=True)
