"""
The peer table: who we talk to, where they listen, and how fast we may send to them.

Static peers come from the deployment YAML; announcements on `/achord/peers` add robots and
move them when their address changes. A robot's id on the wire is a CRC-32 of its name;
two names that collide are refused when the second one is added.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import enum
import zlib


def sender_id_of(robot_id: str) -> int:
    """Return the 32-bit wire id of a robot name."""
    return zlib.crc32(robot_id.encode('utf-8')) & 0xFFFFFFFF


class PeerError(ValueError):
    """A peer entry that cannot be used (bad port, id collision, ...)."""


@dataclass(frozen=True)
class Peer:
    """One peer as configured or announced."""

    robot_id: str
    host: str
    port: int
    rate_bytes_per_s: float
    static: bool = True

    @property
    def sender_id(self) -> int:
        """Return the peer's wire id."""
        return sender_id_of(self.robot_id)


class Change(enum.Enum):
    """What an announcement did to the table."""

    NONE = 'none'
    ADDED = 'added'
    MOVED = 'moved'
    IGNORED = 'ignored'


class PeerTable:
    """Peers by robot id and by wire id."""

    def __init__(self, own_id: str, peers: list[Peer], *, default_rate_bytes_per_s: float,
                 accept_announced: bool) -> None:
        self.own_id = own_id
        self.default_rate_bytes_per_s = default_rate_bytes_per_s
        self.accept_announced = accept_announced
        self.by_id: dict[str, Peer] = {}
        self.by_wire: dict[int, str] = {sender_id_of(own_id): own_id}
        for peer in peers:
            self.add(peer)

    def add(self, peer: Peer) -> None:
        """Add or replace a peer; refuse bad ports and wire-id collisions."""
        if peer.robot_id == self.own_id:
            raise PeerError(f"peer '{peer.robot_id}' is this robot's own id")
        if not peer.robot_id:
            raise PeerError('peer robot id is empty')
        if not 1 <= peer.port <= 65535:
            raise PeerError(f"peer '{peer.robot_id}' port {peer.port} is out of range 1..65535")
        if not peer.host:
            raise PeerError(f"peer '{peer.robot_id}' has an empty host")
        owner = self.by_wire.get(peer.sender_id)
        if owner is not None and owner != peer.robot_id:
            raise PeerError(
                f"peer '{peer.robot_id}' has the same wire id as '{owner}'; rename one")
        self.by_id[peer.robot_id] = peer
        self.by_wire[peer.sender_id] = peer.robot_id

    def get(self, robot_id: str) -> Peer | None:
        """Return a peer by robot id."""
        return self.by_id.get(robot_id)

    def set_rate(self, robot_id: str, rate_bytes_per_s: float) -> Peer | None:
        """Give a known peer a new link budget; return it changed, or None (unknown, same)."""
        known = self.by_id.get(robot_id)
        if known is None or known.rate_bytes_per_s == rate_bytes_per_s:
            return None
        updated = replace(known, rate_bytes_per_s=rate_bytes_per_s)
        self.by_id[robot_id] = updated
        return updated

    def robot_of(self, sender_id: int) -> str | None:
        """Return the robot id behind a wire id, or None if unknown (own id excluded)."""
        robot = self.by_wire.get(sender_id)
        return None if robot == self.own_id else robot

    def announce(self, robot_id: str, host: str, port: int) -> Change:
        """Apply a peer announcement."""
        if robot_id == self.own_id:
            return Change.NONE
        known = self.by_id.get(robot_id)
        if known is None:
            if not self.accept_announced:
                return Change.IGNORED
            try:
                self.add(Peer(robot_id, host, port, self.default_rate_bytes_per_s, static=False))
            except PeerError:
                return Change.IGNORED
            return Change.ADDED
        if (known.host, known.port) == (host, port):
            return Change.NONE
        try:
            self.add(replace(known, host=host, port=port))
        except PeerError:
            return Change.IGNORED
        return Change.MOVED
