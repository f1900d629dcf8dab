"""
The simulated mesh at one instant: who hears whom, at what SNR, and which way datagrams go.

Routing follows what a real mesh does with an airtime/ETX-like metric: above the saturation
SNR a link loses almost nothing and runs at the capped rate, so all such links are equally good;
a route is ranked by its bottleneck SNR capped at saturation (wider first), then by hop count
(fewer first), then by the sum of its link SNRs (larger first, each clipped at `SUM_CLIP_DB`);
remaining ties go to the neighbour whose own route ranks better, then to the name first in
order, so equal inputs give equal routes. Forwarding is by destination, hop by hop,
as in a distance-vector mesh (Babel, BATMAN): every member forwards to the neighbour whose route,
extended by the link to it, ranks best, and `route(src, dst)` is the path a datagram takes by
following those next hops. The bottleneck of every route is the widest capped bottleneck over
all paths; because the ranking is not isotone, hop count and sum are best given the neighbours'
own routes (the equilibrium such a protocol converges to), which is what real meshes do.

Members named in `leaves` never forward for others (a robot whose radio is set up as a mesh
client: only the base and the dropped radios relay); they still send and receive over any
route. That keeps what a robot measures about a place independent of where its teammates
happen to stand, as the comms model assumes with `mesh.robots_relay: false`.

Links are symmetric (radio reciprocity): the SNR function is called once per unordered pair,
with the members in name order. Pure: no sockets, no threads; a snapshot never changes after
`build_snapshot` returns, so threads can share it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np

from achord_sim.radio_channel import ChannelModel

Point = tuple[float, float]
SnrFn = Callable[[Point, Point], float]

# The SNR sum is a tie-break between equally wide, equally short paths; clipping each link
# keeps it bounded so that hop count always dominates it in the single path cost.
SUM_CLIP_DB = 100.0


@dataclass(frozen=True)
class Hop:
    """What one link does to a datagram: the channel applies exactly these values."""

    snr_db: float
    loss: float
    rate_bytes_per_s: float


class MeshSnapshot:
    """Links and destination-based next hops of the mesh at one instant (immutable)."""

    def __init__(self, members: Mapping[str, Point], names: tuple[str, ...],
                 snr: np.ndarray, next_index: np.ndarray, channel: ChannelModel,
                 saturation_snr_db: float) -> None:
        self.members: Mapping[str, Point] = MappingProxyType(dict(members))
        self.saturation_snr_db = saturation_snr_db
        self._names = names
        self._index = {name: i for i, name in enumerate(names)}
        self._positions = tuple((float(members[m][0]), float(members[m][1])) for m in names)
        self._snr = snr
        self._snr.setflags(write=False)
        self._next = next_index
        self._next.setflags(write=False)
        self._channel = channel

    def link_snr_db(self, a: str, b: str) -> float:
        """Return the SNR between two members in dB (-inf if either is unknown or a == b)."""
        i, j = self._index.get(a), self._index.get(b)
        if i is None or j is None or i == j:
            return -math.inf
        return float(self._snr[i, j])

    def hop(self, a: str, b: str) -> Hop | None:
        """Return the link from a to b, or None when there is none (SNR <= 0 dB)."""
        snr = self.link_snr_db(a, b)
        if not snr > 0.0:
            return None
        return Hop(snr, self._channel.loss(snr), self._channel.rate_bytes_per_s(snr))

    def neighbours(self, member: str) -> Mapping[str, Hop]:
        """Return every member that member has a link to, with the link (empty if unknown)."""
        i = self._index.get(member)
        if i is None:
            return MappingProxyType({})
        result = {}
        for j in np.flatnonzero(self._snr[i] > 0.0):
            hop = self.hop(member, self._names[j])
            if hop is not None:
                result[self._names[j]] = hop
        return MappingProxyType(result)

    def next_hop(self, at: str, dst: str) -> str | None:
        """Return the member `at` forwards to for dst (None: unreachable, unknown or at dst)."""
        i, j = self._index.get(at), self._index.get(dst)
        if i is None or j is None or i == j:
            return None
        k = int(self._next[i, j])
        return None if k < 0 else self._names[k]

    def route(self, src: str, dst: str) -> tuple[str, ...]:
        """Return the members a datagram visits from src to dst, both included (() if none)."""
        if src not in self._index or dst not in self._index:
            return ()
        path = [src]
        while path[-1] != dst:
            nxt = self.next_hop(path[-1], dst)
            if nxt is None or len(path) > len(self._names):
                return ()  # unreachable (the length guard cannot trigger: see the module doc)
            path.append(nxt)
        return tuple(path)

    def bottleneck_snr_db(self, src: str, dst: str) -> float:
        """Return the weakest link SNR of route(src, dst) (-inf if unreachable, inf if same)."""
        path = self.route(src, dst)
        if not path:
            return -math.inf
        return min((self.link_snr_db(a, b) for a, b in zip(path, path[1:])), default=math.inf)


def build_snapshot(members: Mapping[str, Point], *, channel: ChannelModel, snr_db: SnrFn,
                   saturation_snr_db: float = 20.0,
                   previous: MeshSnapshot | None = None,
                   leaves: frozenset[str] = frozenset()) -> MeshSnapshot:
    """
    Evaluate every link once and compute the next hop of every (member, destination).

    With `previous` (a snapshot built with the same snr_db), the SNR of a pair whose two
    positions are unchanged is reused instead of evaluated again: the base and dropped radios
    do not move, so only the pairs involving a moving robot cost an snr_db call.
    """
    if not saturation_snr_db > 0.0:
        raise ValueError(f'saturation_snr_db = {saturation_snr_db} must be > 0')
    names = tuple(sorted(members))
    positions = [(float(members[m][0]), float(members[m][1])) for m in names]
    n = len(names)
    old = [-1] * n
    if previous is not None:
        for i, name in enumerate(names):
            k = previous._index.get(name)
            if k is not None and previous._positions[k] == positions[i]:
                old[i] = k
        old_snr = previous._snr.tolist()
    snr = np.full((n, n), -np.inf)
    for i in range(n):
        for j in range(i + 1, n):
            if old[i] >= 0 and old[j] >= 0:
                value = old_snr[old[i]][old[j]]
            else:
                value = float(snr_db(positions[i], positions[j]))
            snr[i, j] = snr[j, i] = value if not math.isnan(value) else -math.inf
    relay = np.array([name not in leaves for name in names], dtype=bool)
    return MeshSnapshot(members, names, snr, _next_hops(snr, saturation_snr_db, relay),
                        channel, saturation_snr_db)


def _next_hops(snr: np.ndarray, saturation_snr_db: float,
               relay: np.ndarray | None = None) -> np.ndarray:
    """
    Return next[u, d]: the neighbour u forwards to for destination d (-1: none, or u == d).

    One generalised Dijkstra per destination, all destinations at once (row d of every array
    is destination d). A route's label (capped bottleneck, hops, SNR sum) is folded into one
    float key, larger is better: the capped bottleneck enters as its rank among the distinct
    capped link SNRs, so the fold is exact and the rank can be read back from the key. The
    metric is strictly monotone (extending a route always makes it worse), so Dijkstra computes
    the equilibrium a distance-vector mesh settles in: every member takes the neighbour whose
    route, extended by the link to it, is best; and no candidate can beat a settled member.
    A member with relay False is settled (it has its own route) but never extended through,
    except as the destination itself.
    """
    n = snr.shape[0]
    parent = np.full((n, n), -1, dtype=np.int64)
    link = snr > 0.0
    np.fill_diagonal(link, False)
    if not link.any():
        return parent
    capped = np.minimum(snr, saturation_snr_db)
    levels = np.unique(capped[link])
    per_hop = SUM_CLIP_DB * n + 1.0  # more than any route's SNR sum
    per_rank = per_hop * (n + 1)  # more than any hop count and sum can add
    rank_key = np.where(link, np.searchsorted(levels, capped), 0) * per_rank
    # Extending a route by link u-v: one hop more, the link's SNR added to the sum.
    step = np.where(link, np.clip(snr, 0.0, SUM_CLIP_DB) - per_hop, -np.inf)
    rows = np.arange(n)
    diagonal = rows * (n + 1)
    flat_rows = rows * n
    key = np.full((n, n), -np.inf)
    key.put(diagonal, len(levels) * per_rank + n * per_hop)  # each destination's own label
    open_key = key.copy()
    flat_key, flat_open = key.reshape(-1), open_key.reshape(-1)
    candidate = np.empty((n, n))
    better = np.empty((n, n), dtype=bool)
    for _ in range(n):
        u = open_key.argmax(axis=1)
        at_u = flat_rows + u
        key_u = flat_key.take(at_u)
        if not key_u.max() > -np.inf:
            break
        flat_open.put(at_u, -np.inf)
        # The bottleneck narrows to the link's rank when the link is the weaker one.
        np.subtract(np.floor(key_u / per_rank)[:, None] * per_rank, rank_key.take(u, axis=0),
                    out=candidate)
        np.maximum(candidate, 0.0, out=candidate)
        np.subtract(step.take(u, axis=0), candidate, out=candidate)
        candidate += key_u[:, None]
        if relay is not None:
            # Row d extends from u: only a relay, or d itself (a leaf's own neighbours reach it).
            candidate[~relay[u] & (u != rows), :] = -np.inf
        np.greater(candidate, key, out=better)
        np.copyto(key, candidate, where=better)
        np.copyto(open_key, candidate, where=better)
        np.copyto(parent, u[:, None], where=better)
    return np.ascontiguousarray(parent.T)
