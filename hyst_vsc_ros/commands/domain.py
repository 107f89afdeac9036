"""A free ROS domain for ``hyst-vsc bringup`` when ``ROS_DOMAIN_ID`` is not set.

Two bring-ups on one domain would share their topics.  Without ``--domain-id`` and
``ROS_DOMAIN_ID``, bringup takes a domain that no process on this machine uses and holds
it while it runs (docs/ros-guide.md, "Several systems side by side").

A domain d is in use when a UDP port of its range is bound: Fast DDS and Cyclone DDS use
7400 + 250 d + 0..249 (the RTPS port mapping, PB 7400, DG 250).  A domain is claimed by
binding the last port of its range (a participant index no run reaches): the bind is
atomic, so two bring-ups that look at the same moment cannot both claim one domain, and
the claim ends with the process.  Domains 1..100 keep every port below Linux's ephemeral
range (32768 and up).
"""

from __future__ import annotations

import random
import socket

__all__ = ["DOMAINS", "claim_free_domain", "domain_in_use"]

_PORT_BASE, _PORTS_PER_DOMAIN = 7400, 250
#: The domains bringup picks from.
DOMAINS = range(1, 101)
_UDP_TABLES = ("/proc/net/udp", "/proc/net/udp6")


def _bound_udp_ports() -> set[int]:
    ports: set[int] = set()
    for table in _UDP_TABLES:
        try:
            with open(table) as f:
                next(f)
                ports.update(int(line.split()[1].rsplit(":", 1)[1], 16) for line in f)
        except (OSError, StopIteration, IndexError, ValueError):
            continue
    return ports


def domain_in_use(domain: int, ports: set[int] | None = None) -> bool:
    """A UDP port of ``domain``'s range is bound on this machine."""
    lo = _PORT_BASE + _PORTS_PER_DOMAIN * domain
    return any(lo <= p < lo + _PORTS_PER_DOMAIN for p in
               (_bound_udp_ports() if ports is None else ports))


def claim_free_domain() -> tuple[int, socket.socket] | None:
    """A domain no process here uses, and the socket that holds it (close it to release);
    None when every domain of :data:`DOMAINS` is busy.  Candidates start at random."""
    used = _bound_udp_ports()
    domains = list(DOMAINS)
    start = random.SystemRandom().randrange(len(domains))
    for d in domains[start:] + domains[:start]:
        if domain_in_use(d, used):
            continue
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind(("0.0.0.0", _PORT_BASE + _PORTS_PER_DOMAIN * (d + 1) - 1))
        except OSError:
            sock.close()
            continue
        return d, sock
    return None
