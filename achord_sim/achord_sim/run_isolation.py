"""
Keep a simulated mission to itself: its own DDS domain and UDP/TCP ports nobody else holds.

A mission on the ambient domain (0 unless ROS_DOMAIN_ID says otherwise) shares its DDS graph
with whatever else runs on the machine: a second mission's /base nodes, a user's rviz, a test
run. And a port of its layout already bound elsewhere makes a bridge stop at start-up. So,
before anything starts:

- the domain: `--domain-id`, or ROS_DOMAIN_ID when the environment sets it, otherwise one
  claimed for the run (`achord_common.domain_claim`, as test sessions claim theirs);
- the ports: every port of the layout is bound once here, as the nodes will bind it; an
  explicit `--port-base` that is taken is an error naming the port, the template's default
  moves up in steps of 1000 until a whole free set is found. A candidate that overlaps the
  ports the run's own DDS domain opens (its discovery and first participants' ports) is
  skipped too: DDS would take them after the check.
"""

from __future__ import annotations

import socket
from typing import Callable

from achord_sim.deployment import HOST, Layout

# RTPS well-known ports (DDSI-RTPS 9.6.1.1): PB + DG * domain, then d0 / d1 + PG * participant.
_RTPS_PB, _RTPS_DG = 7400, 250
#: Ports of a domain's block its DDS opens for discovery and the first 20 participants.
DDS_PORTS_USED = 10 + 2 * 20
PORT_BASE_STEP = 1000
PORT_BASE_TRIES = 20
MAX_PORT = 65535

UDP, TCP = 'udp', 'tcp'


class IsolationError(ValueError):
    """The run cannot have ports of its own; the message says which and why."""


def layout_ports(layout: Layout) -> list[tuple[str, int]]:
    """Return every (protocol, port) the mission's processes bind on HOST."""
    members = layout.members()
    return ([(UDP, layout.bridge_port(m)) for m in members]
            + [(UDP, layout.mesh_port(m)) for m in members]
            + [(TCP, layout.radio_api_port)])


def port_free(protocol: str, port: int, host: str = HOST) -> bool:
    """Return whether a node could bind this port now (bound once and let go)."""
    kind = socket.SOCK_DGRAM if protocol == UDP else socket.SOCK_STREAM
    with socket.socket(socket.AF_INET, kind) as probe:
        if protocol == TCP:  # the radio API's server sets it too: TIME_WAIT is no conflict
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError:
            return False
    return True


def dds_ports(domain_id: int) -> range:
    """Return the ports the domain's DDS opens for discovery and its first participants."""
    start = _RTPS_PB + _RTPS_DG * domain_id
    return range(start, start + DDS_PORTS_USED)


def choose_port_base(layout_for: Callable[[int], Layout], first: int, *, explicit: bool,
                     domain_id: int, start: int = 0,
                     is_free: Callable[[str, int], bool] = port_free) -> int:
    """
    Return a port base whose layout's ports are all free and clear of the domain's DDS ports.

    explicit (the user's --port-base): that base or an IsolationError naming the first port in
    the way; otherwise first + k * 1000 for k = start, start + 1, ... (PORT_BASE_TRIES of them,
    round). A run on a claimed domain d starts at k = d - 1: missions started together on
    domains of their own do not race for one set of ports.
    """
    reserved = dds_ports(domain_id)
    tries = 1 if explicit else PORT_BASE_TRIES
    problems = []
    for attempt in range(tries):
        base = first + (start + attempt) % PORT_BASE_TRIES * PORT_BASE_STEP
        ports = layout_ports(layout_for(base))
        problem = _problem(ports, reserved, domain_id, is_free)
        if problem is None:
            return base
        problems.append(f'{base}: {problem}')
    if explicit:
        raise IsolationError(f'--port-base {first}: {problem}; choose another --port-base')
    last = first + (PORT_BASE_TRIES - 1) * PORT_BASE_STEP
    raise IsolationError(f'no free port base among {first}..{last} in steps of '
                         f'{PORT_BASE_STEP} ({problems[0]}, ...): pass --port-base')


def _problem(ports: list[tuple[str, int]], reserved: range, domain_id: int,
             is_free: Callable[[str, int], bool]) -> str | None:
    for protocol, port in ports:
        if not 0 < port <= MAX_PORT:
            return f'port {port} is out of range 1..{MAX_PORT}'
        if port in reserved:
            return f'{protocol.upper()} port {port} is one DDS domain {domain_id} opens'
        if not is_free(protocol, port):
            return f'{protocol.upper()} port {port} is in use (another mission?)'
    return None
