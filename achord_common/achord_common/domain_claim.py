"""
A DDS domain of its own for a run: a simulated mission, a test session.

A run on the ambient domain (0 unless ROS_DOMAIN_ID says otherwise) shares its DDS graph with
whatever else runs on the machine. `claim_domain` returns the domain asked for, else the
environment's ROS_DOMAIN_ID (the user's choice, as ament's isolated tests keep it), else one of
1..100 claimed for the run by holding a TCP port (32768 + id, the convention of ROS 2's
`domain_coordinator`, so missions, test sessions and ament's isolated tests never pick the
same one). Sockets only: no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import socket
from typing import Iterable, Mapping

DOMAIN_ENV = 'ROS_DOMAIN_ID'
#: The claim ports of ROS 2's domain_coordinator: 32768 + domain id, above every DDS port of
#: domains 0..100.
CLAIM_PORT_BASE = 32768
CLAIMABLE_DOMAINS = range(1, 101)
#: The largest domain id ROS 2 accepts with Fast DDS's default port mapping.
MAX_DOMAIN_ID = 232


class DomainError(ValueError):
    """No domain for the run; the message says why."""


@dataclass
class DomainClaim:
    """The run's DDS domain, and the socket that holds it for the run when it was claimed."""

    domain_id: int
    claimed: bool
    _holder: socket.socket | None = None

    def release(self) -> None:
        """Let another run have the domain."""
        if self._holder is not None:
            self._holder.close()
            self._holder = None


def claim_domain(environ: Mapping[str, str], requested: int | None = None,
                 candidates: Iterable[int] = CLAIMABLE_DOMAINS) -> DomainClaim:
    """Return the run's domain: requested (--domain-id), else ROS_DOMAIN_ID, else claimed."""
    if requested is not None:
        return DomainClaim(_checked(requested, '--domain-id'), claimed=False)
    given = environ.get(DOMAIN_ENV, '').strip()
    if given:
        try:
            domain = int(given)
        except ValueError:
            raise DomainError(f'{DOMAIN_ENV}={given!r} is not an integer') from None
        return DomainClaim(_checked(domain, DOMAIN_ENV), claimed=False)
    for domain in candidates:
        holder = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        try:
            holder.bind(('', CLAIM_PORT_BASE + domain))
        except OSError:
            holder.close()
            continue
        return DomainClaim(domain, claimed=True, _holder=holder)
    raise DomainError('every DDS domain 1..100 is claimed by another run: pass '
                      f'--domain-id or set {DOMAIN_ENV}')


def _checked(domain: int, source: str) -> int:
    if not 0 <= domain <= MAX_DOMAIN_ID:
        raise DomainError(f'{source} {domain} is out of range 0..{MAX_DOMAIN_ID}')
    return domain
