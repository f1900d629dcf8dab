"""
The Information RoadMap: where the robots have been, where comms were strong, how to get back.

Typed nodes (frontier, breadcrumb, comms checkpoint with its bottleneck SNR, dropped radio,
radio-deployment intent, base) joined by traversable edges with travel costs.

Robots and base exchange deltas and merge them. Each node and edge is a last-writer-wins
register ordered by (stamp_ns, origin, content): a total order, so merging is commutative,
associative and idempotent and every IRM that has seen the same records holds the same graph,
whatever order they came in. Deletions are tombstones, so a late old record cannot resurrect
what was removed. Records stamped too far in the future (clock skew) would win every later
write, so they are rejected and counted instead.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
import enum
import heapq
import math
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np
from numpy.typing import NDArray

from achord_comms_model.comms_class import CommsClass, CommsThresholds
from achord_comms_model.errors import (CommsModelError, InvalidDistanceError,
                                       InvalidPositionError, UnknownNodeError,
                                       UnknownNodeTypeError)
from achord_comms_model.geometry import as_position, distance, Position

NodeId = str
EdgeKey = tuple[str, str]

# IRM id of a dropped radio: this prefix and the radio's mesh id (e.g. 'radio:spot1/radio0').
RADIO_NODE_PREFIX = 'radio:'


def radio_node_id(radio_id: str) -> NodeId:
    """Return the IRM id of a radio, the same for whoever writes it (mesh/nodes, drop claims)."""
    return f'{RADIO_NODE_PREFIX}{radio_id}'


class IrmNodeType(enum.IntEnum):
    """Values equal achord_msgs/IrmNode.TYPE_*."""

    FRONTIER = 1
    BREADCRUMB = 2
    COMMS_CHECKPOINT = 3
    DROPPED_RADIO = 4
    RADIO_DEPLOYMENT_INTENT = 5
    BASE = 6

    @classmethod
    def parse(cls, value: 'int | str | IrmNodeType') -> 'IrmNodeType':
        """Read a type from its number or name; anything else is UnknownNodeTypeError."""
        try:
            if isinstance(value, str):
                return cls[value.strip().upper().replace('-', '_')]
            return cls(int(value))
        except (KeyError, ValueError):
            allowed = ', '.join(f'{m.name.lower()}={m.value}' for m in cls)
            raise UnknownNodeTypeError(
                f'unknown IRM node type {value!r} (expected one of: {allowed})') from None


@dataclass(frozen=True)
class IrmNode:
    """One IRM node as a last-writer-wins record."""

    id: NodeId
    type: IrmNodeType
    position: Position
    # Write time in ns since the epoch, and the robot that wrote it: the LWW order.
    stamp_ns: int
    origin: str
    # Bottleneck SNR at a comms checkpoint in dB (NaN: unknown or not a checkpoint).
    snr_db: float = math.nan
    # Free text: the radio id of a dropped radio, the robot that intends a deployment, ...
    label: str = ''
    deleted: bool = False

    def __post_init__(self) -> None:
        if not self.id:
            raise CommsModelError('IRM node id must not be empty')
        if not isinstance(self.type, IrmNodeType):
            raise UnknownNodeTypeError(f'IRM node {self.id!r} has unknown type {self.type!r}')
        if len(self.position) != 3 or not all(math.isfinite(c) for c in self.position):
            raise InvalidPositionError(
                f'IRM node {self.id!r} position {self.position} is not finite')
        _check_stamp(self.stamp_ns, f'IRM node {self.id!r}')
        if math.isinf(self.snr_db):
            raise CommsModelError(f'IRM node {self.id!r} snr_db = {self.snr_db} (NaN or finite)')

    def order_key(self) -> tuple[object, ...]:
        """Return the LWW order: newest stamp wins, then origin, then content (total order)."""
        snr = -math.inf if math.isnan(self.snr_db) else self.snr_db
        return (self.stamp_ns, self.origin, self.deleted, int(self.type), self.position, snr,
                self.label)


@dataclass(frozen=True)
class IrmEdge:
    """A traversable connection between two nodes as a last-writer-wins record (a < b)."""

    a: NodeId
    b: NodeId
    # Travel cost, in metres of driving.
    cost_m: float
    stamp_ns: int
    origin: str
    # False: known to be blocked (kept so the block wins over older "open" records).
    traversable: bool = True
    deleted: bool = False

    def __post_init__(self) -> None:
        if not self.a or not self.b or self.a == self.b:
            raise CommsModelError(f'IRM edge {self.a!r}-{self.b!r} must join two distinct nodes')
        if self.a > self.b:
            a, b = self.b, self.a
            object.__setattr__(self, 'a', a)
            object.__setattr__(self, 'b', b)
        if not (math.isfinite(self.cost_m) and self.cost_m >= 0):
            raise InvalidDistanceError(
                f'IRM edge {self.a}-{self.b} cost_m = {self.cost_m} must be finite and >= 0')
        _check_stamp(self.stamp_ns, f'IRM edge {self.a}-{self.b}')

    @property
    def key(self) -> EdgeKey:
        """Return the edge's identity (its endpoints, sorted)."""
        return (self.a, self.b)

    def order_key(self) -> tuple[object, ...]:
        """Return the LWW order (see IrmNode.order_key)."""
        return (self.stamp_ns, self.origin, self.deleted, self.traversable, self.cost_m)


@dataclass(frozen=True)
class IrmDelta:
    """Records changed in (from_version, to_version] of the sender's IRM."""

    origin: str
    from_version: int
    to_version: int
    nodes: tuple[IrmNode, ...] = ()
    edges: tuple[IrmEdge, ...] = ()


@dataclass
class MergeResult:
    """What a merge did; rejections are counted by reason."""

    nodes_applied: int = 0
    edges_applied: int = 0
    unchanged: int = 0
    rejected: Counter[str] = field(default_factory=Counter)

    @property
    def applied(self) -> int:
        """Return how many records changed the graph."""
        return self.nodes_applied + self.edges_applied


@dataclass(frozen=True)
class PathResult:
    """A checkpoint found by travel distance, with the way there."""

    node: IrmNode
    # Node ids from the start (first node reached) to the checkpoint.
    path: tuple[NodeId, ...]
    # Travel distance including the leg from a free start position, in m.
    distance_m: float


@dataclass(frozen=True)
class IrmConfig:
    """IRM behaviour that a deployment may tune."""

    thresholds: CommsThresholds = CommsThresholds()
    # Records stamped further than this ahead of our clock are rejected, in s.
    max_future_skew_s: float = 5.0
    # A free position joins the graph at up to this many nearest nodes ...
    attach_neighbours: int = 1
    # ... within this radius (the nearest one always, if none is inside), in m.
    attach_radius_m: float = 15.0
    # Whether the base counts as a strong checkpoint for the nearest-checkpoint queries.
    base_is_strong: bool = True

    def __post_init__(self) -> None:
        if not (self.max_future_skew_s >= 0 and math.isfinite(self.max_future_skew_s)):
            raise CommsModelError(
                f'max_future_skew_s = {self.max_future_skew_s} must be finite and >= 0')
        if self.attach_neighbours < 1:
            raise CommsModelError(f'attach_neighbours = {self.attach_neighbours} must be >= 1')
        if not self.attach_radius_m >= 0:
            raise CommsModelError(f'attach_radius_m = {self.attach_radius_m} must be >= 0')


class Irm:
    """One robot's (or the base's) copy of the IRM."""

    def __init__(self, *, origin: str, now_ns: Callable[[], int],
                 config: IrmConfig = IrmConfig()) -> None:
        if not origin:
            raise CommsModelError('IRM origin (robot id) must not be empty')
        self.origin = origin
        self.config = config
        self._now_ns = now_ns
        self.version = 0
        self.counters: Counter[str] = Counter()
        self._nodes: dict[NodeId, tuple[IrmNode, int]] = {}
        self._edges: dict[EdgeKey, tuple[IrmEdge, int]] = {}
        self._incident: dict[NodeId, set[EdgeKey]] = {}
        # Travel queries run on integer slots (one per node id ever seen), about twice as
        # fast as string-keyed dicts: 10,000 nodes are searched in well under 20 ms.
        self._spatial = _SpatialIndex()
        self._adjacency: list[dict[int, float]] = []
        self._strong = bytearray()
        self.topology_version = 0
        self._base_distances: tuple[int, list[float]] | None = None

    # ----------------------------------------------------------------- reading
    def node(self, node_id: NodeId) -> IrmNode:
        """Return a live node, or raise UnknownNodeError."""
        entry = self._nodes.get(node_id)
        if entry is None or entry[0].deleted:
            raise UnknownNodeError(f"IRM has no node '{node_id}'")
        return entry[0]

    def record(self, node_id: NodeId) -> IrmNode | None:
        """Return the node record held for an id, tombstone included (None: never heard of)."""
        entry = self._nodes.get(node_id)
        return None if entry is None else entry[0]

    def nodes_within(self, position: Sequence[float], radius_m: float,
                     node_type: IrmNodeType | None = None) -> list[IrmNode]:
        """Return the live nodes (optionally of one type) within radius_m of a position."""
        pos = as_position(position, what='query position')
        names = self._spatial.ids
        found = (self._nodes[names[k]][0] for k in self._spatial.within(pos, radius_m))
        return [n for n in found if node_type is None or n.type is node_type]

    def nodes(self, node_type: IrmNodeType | None = None) -> list[IrmNode]:
        """Return the live nodes, optionally of one type."""
        return [n for n, _ in self._nodes.values()
                if not n.deleted and (node_type is None or n.type is node_type)]

    def edges(self) -> list[IrmEdge]:
        """Return the live edges, blocked ones included."""
        return [e for e, _ in self._edges.values() if not e.deleted]

    def neighbours(self, node_id: NodeId) -> dict[NodeId, float]:
        """Return the traversable neighbours of a node with their costs."""
        slot = self._spatial.slot.get(node_id)
        if slot is None:
            return {}
        names = self._spatial.ids
        return {names[v]: cost for v, cost in self._adjacency[slot].items()}

    def comms_class(self, node: IrmNode) -> CommsClass:
        """Return a node's comms class (base: strong; non-checkpoints: from their SNR too)."""
        if node.type is IrmNodeType.BASE:
            return CommsClass.STRONG
        return self.config.thresholds.classify(node.snr_db)

    def state(self) -> tuple[dict[NodeId, IrmNode], dict[EdgeKey, IrmEdge]]:
        """Return every record including tombstones (what two equal IRMs agree on)."""
        return ({k: n for k, (n, _) in self._nodes.items()},
                {k: e for k, (e, _) in self._edges.items()})

    def delta_since(self, version: int) -> IrmDelta:
        """Return every record changed after `version` (0: the whole graph)."""
        if version < 0:
            raise CommsModelError(f'version = {version} must be >= 0')
        nodes = tuple(n for n, v in self._nodes.values() if v > version)
        edges = tuple(e for e, v in self._edges.values() if v > version)
        return IrmDelta(self.origin, min(version, self.version), self.version, nodes, edges)

    # ----------------------------------------------------------------- local writes
    def upsert_node(self, node_id: NodeId, node_type: 'IrmNodeType | int | str',
                    position: Sequence[float], *, snr_db: float = math.nan,
                    label: str = '') -> IrmNode:
        """
        Write a node as this robot, stamped so it supersedes any record we hold.

        Writing what the IRM already holds is a no-op, so repeated updates cost no traffic.
        """
        kind = IrmNodeType.parse(node_type)
        pos = as_position(position, what=f"IRM node '{node_id}'")
        entry = self._nodes.get(node_id)
        if entry is not None and not entry[0].deleted and _same_content(
                entry[0], kind, pos, float(snr_db), label):
            return entry[0]
        record = IrmNode(node_id, kind, pos, self._local_stamp(entry), self.origin,
                         float(snr_db), label)
        self._apply_node(record)
        return record

    def remove_node(self, node_id: NodeId) -> IrmNode:
        """Delete a node (a tombstone that travels like any other write)."""
        old = self.node(node_id)
        record = replace(old, stamp_ns=self._local_stamp(self._nodes[node_id]),
                         origin=self.origin, deleted=True)
        self._apply_node(record)
        return record

    def upsert_edge(self, a: NodeId, b: NodeId, *, cost_m: float | None = None,
                    traversable: bool = True) -> IrmEdge:
        """
        Write an edge between two live nodes (else UnknownNodeError), whatever its cost.

        cost_m defaults to the straight-line distance between the ends. Merged records
        (merge_records) may still name ends not heard yet: they start working when they arrive.
        """
        ends = self.node(a).position, self.node(b).position
        if cost_m is None:
            cost_m = distance(*ends)
        key = (a, b) if a < b else (b, a)
        record = IrmEdge(a, b, float(cost_m), self._local_stamp(self._edges.get(key)),
                         self.origin, traversable)
        self._apply_edge(record)
        return record

    def remove_edge(self, a: NodeId, b: NodeId) -> IrmEdge:
        """Delete an edge."""
        key = (a, b) if a < b else (b, a)
        entry = self._edges.get(key)
        if entry is None or entry[0].deleted:
            raise UnknownNodeError(f'IRM has no edge {key[0]}-{key[1]}')
        record = replace(entry[0], stamp_ns=self._local_stamp(entry), origin=self.origin,
                         deleted=True)
        self._apply_edge(record)
        return record

    def _local_stamp(self, entry: tuple[IrmNode | IrmEdge, int] | None) -> int:
        stamp = int(self._now_ns())
        return stamp if entry is None else max(stamp, entry[0].stamp_ns + 1)

    # ----------------------------------------------------------------- merging
    def merge(self, delta: IrmDelta) -> MergeResult:
        """Merge records from another IRM; see merge_records."""
        return self.merge_records(delta.nodes, delta.edges)

    def merge_records(self, nodes: Iterable[IrmNode], edges: Iterable[IrmEdge]) -> MergeResult:
        """Apply each record that wins its LWW comparison; reject future-stamped ones."""
        result = MergeResult()
        horizon = int(self._now_ns()) + int(self.config.max_future_skew_s * 1e9)
        for node in nodes:
            if node.stamp_ns > horizon:
                result.rejected['future_stamp'] += 1
                continue
            current = self._nodes.get(node.id)
            if current is not None and node.order_key() <= current[0].order_key():
                result.unchanged += 1
                continue
            self._apply_node(node)
            result.nodes_applied += 1
        for edge in edges:
            if edge.stamp_ns > horizon:
                result.rejected['future_stamp'] += 1
                continue
            current_edge = self._edges.get(edge.key)
            if current_edge is not None and edge.order_key() <= current_edge[0].order_key():
                result.unchanged += 1
                continue
            self._apply_edge(edge)
            result.edges_applied += 1
        for reason, count in result.rejected.items():
            self.counters[f'merge_rejected_{reason}'] += count
        self.counters['merge_applied'] += result.applied
        return result

    def _apply_node(self, node: IrmNode) -> None:
        old = self._nodes.get(node.id)
        self.version += 1
        self._nodes[node.id] = (node, self.version)
        was_live = old is not None and not old[0].deleted
        slot = self._slot_of(node.id)
        if node.deleted:
            self._spatial.remove(node.id)
        else:
            self._spatial.set(node.id, node.position)
        self._strong[slot] = not node.deleted and self._is_strong(node)
        if was_live != (not node.deleted) or (node.type is IrmNodeType.BASE) or (
                old is not None and old[0].type is IrmNodeType.BASE):
            for key in self._incident.get(node.id, ()):
                self._relink(key)
            self._base_distances = None

    def _apply_edge(self, edge: IrmEdge) -> None:
        self.version += 1
        self._edges[edge.key] = (edge, self.version)
        self._incident.setdefault(edge.a, set()).add(edge.key)
        self._incident.setdefault(edge.b, set()).add(edge.key)
        self._relink(edge.key)

    def _slot_of(self, node_id: NodeId) -> int:
        slot = self._spatial.slot_for(node_id)
        while len(self._adjacency) <= slot:
            self._adjacency.append({})
            self._strong.append(0)
        return slot

    def _relink(self, key: EdgeKey) -> None:
        """Put an edge in or out of the adjacency used for travel queries."""
        edge = self._edges[key][0]
        a, b = self._slot_of(key[0]), self._slot_of(key[1])
        live = (not edge.deleted and edge.traversable and self._is_live(key[0])
                and self._is_live(key[1]))
        if live:
            if self._adjacency[a].get(b) == edge.cost_m:
                return
            self._adjacency[a][b] = edge.cost_m
            self._adjacency[b][a] = edge.cost_m
        else:
            if b not in self._adjacency[a]:
                return
            del self._adjacency[a][b]
            del self._adjacency[b][a]
        self.topology_version += 1
        self._base_distances = None

    def _is_live(self, node_id: NodeId) -> bool:
        entry = self._nodes.get(node_id)
        return entry is not None and not entry[0].deleted

    # ----------------------------------------------------------------- queries
    def nearest_strong_checkpoint(self, *, position: Sequence[float] | None = None,
                                  from_node: NodeId | None = None) -> PathResult | None:
        """Return the strong checkpoint with the shortest travel distance, with the path."""
        return self._search(self._starts(position, from_node), None)

    def strong_checkpoint_closer_to_base(self, checkpoint_id: NodeId) -> PathResult | None:
        """
        Return the nearest strong checkpoint whose travel distance to base is shorter.

        For return-to-comms: the chosen checkpoint did not drain the backlog in time, so go
        to one nearer the base.
        """
        self.node(checkpoint_id)
        to_base = self._distances_to_base()
        start = self._spatial.slot[checkpoint_id]
        limit = to_base[start]
        if math.isinf(limit):
            self.counters['query_checkpoint_not_connected_to_base'] += 1
        return self._search({start: 0.0}, (to_base, limit))

    def distance_to_base(self, node_id: NodeId) -> float:
        """Return the travel distance from a node to the base, in m (inf if not connected)."""
        self.node(node_id)
        return self._distances_to_base()[self._spatial.slot[node_id]]

    def _is_strong(self, node: IrmNode) -> bool:
        if node.type is IrmNodeType.BASE:
            return self.config.base_is_strong
        return (node.type is IrmNodeType.COMMS_CHECKPOINT
                and self.config.thresholds.classify(node.snr_db) is CommsClass.STRONG)

    def _starts(self, position: Sequence[float] | None,
                from_node: NodeId | None) -> dict[int, float]:
        if (position is None) == (from_node is None):
            raise CommsModelError('give exactly one of position or from_node')
        if from_node is not None:
            self.node(from_node)
            return {self._spatial.slot[from_node]: 0.0}
        pos = as_position(position, what='query position')  # type: ignore[arg-type]
        return self._spatial.nearest(pos, self.config.attach_neighbours,
                                     self.config.attach_radius_m)

    def _search(self, starts: Mapping[int, float],
                closer_than: tuple[list[float], float] | None) -> PathResult | None:
        """
        Multi-source Dijkstra that stops at the first strong node it settles.

        With closer_than = (distance to base per slot, limit) the node must also be nearer
        the base than the limit.
        """
        n = len(self._adjacency)
        inf = math.inf
        dist = [inf] * n
        parent = [-1] * n
        heap = [(d, slot) for slot, d in starts.items()]
        for d, slot in heap:
            dist[slot] = d
        heapq.heapify(heap)
        adjacency, strong = self._adjacency, self._strong
        pop, push = heapq.heappop, heapq.heappush
        to_base, limit = closer_than if closer_than is not None else (None, inf)
        settled = 0
        while heap:
            d, u = pop(heap)
            if d > dist[u]:
                continue  # a longer copy of a node already settled (lazy deletion)
            settled += 1
            if strong[u] and (to_base is None or to_base[u] < limit):
                path = [u]
                while parent[path[-1]] >= 0:
                    path.append(parent[path[-1]])
                self.counters['query_settled_nodes'] += settled
                names = self._spatial.ids
                return PathResult(self._nodes[names[u]][0],
                                  tuple(names[k] for k in reversed(path)), d)
            for v, cost in adjacency[u].items():
                nd = d + cost
                if nd < dist[v]:
                    dist[v] = nd
                    parent[v] = u
                    push(heap, (nd, v))
        self.counters['query_not_found'] += 1
        return None

    def _distances_to_base(self) -> list[float]:
        if self._base_distances is not None and \
                self._base_distances[0] == self.topology_version:
            return self._base_distances[1]
        bases = self.nodes(IrmNodeType.BASE)
        if not bases:
            raise UnknownNodeError('IRM has no base node: distances to base are undefined')
        n = len(self._adjacency)
        dist = [math.inf] * n
        source = self._spatial.slot[bases[0].id]
        dist[source] = 0.0
        heap = [(0.0, source)]
        adjacency = self._adjacency
        pop, push = heapq.heappop, heapq.heappush
        while heap:
            d, u = pop(heap)
            if d > dist[u]:
                continue
            for v, cost in adjacency[u].items():
                nd = d + cost
                if nd < dist[v]:
                    dist[v] = nd
                    push(heap, (nd, v))
        self._base_distances = (self.topology_version, dist)
        return dist

    # ----------------------------------------------------------------- comms refresh
    def refresh_checkpoints(self, predict_snr_db: Callable[[NDArray[np.float64]],
                                                           NDArray[np.float64]], *,
                            tolerance_db: float = 0.5, keep_better: bool = True) -> int:
        """
        Re-evaluate checkpoint SNRs with the comms model (after radios were added).

        predict_snr_db maps (n, 3) positions to bottleneck SNRs (non-finite: no prediction, the
        checkpoint is left alone). keep_better keeps a recorded SNR that beats the prediction,
        since a new radio cannot make a checkpoint worse.
        Returns how many checkpoints changed (each change is a normal local write).
        """
        checkpoints = self.nodes(IrmNodeType.COMMS_CHECKPOINT)
        if not checkpoints:
            return 0
        positions = np.array([n.position for n in checkpoints], dtype=np.float64)
        predicted = np.asarray(predict_snr_db(positions), dtype=np.float64)
        if predicted.shape != (len(checkpoints),):
            raise CommsModelError(
                f'prediction has shape {predicted.shape}, expected ({len(checkpoints)},)')
        changed = 0
        for node, snr in zip(checkpoints, predicted):
            if not math.isfinite(snr):
                # No prediction (no route, or not asked): keep what we know, never guess.
                self.counters['checkpoints_without_prediction'] += 1
                continue
            if keep_better and not math.isnan(node.snr_db):
                snr = max(snr, node.snr_db)
            if not math.isnan(node.snr_db) and abs(snr - node.snr_db) <= tolerance_db:
                continue
            self.upsert_node(node.id, node.type, node.position, snr_db=float(snr),
                             label=node.label)
            changed += 1
        self.counters['checkpoints_refreshed'] += changed
        return changed


def write_radio(irm: Irm, radio_id: str, position: Sequence[float] | None) -> bool:
    """
    Write a dropped radio as node 'radio:<id>' (position None: it is gone, tombstone it).

    The one place radios become IRM nodes, whoever reports them (mesh/nodes, drop claims).
    Identical content is a no-op, so servers that all hear the radio converge.
    Returns whether the IRM changed.
    """
    if not radio_id:
        raise CommsModelError('radio id must not be empty')
    node_id = radio_node_id(radio_id)
    if position is None:
        try:
            irm.remove_node(node_id)
        except UnknownNodeError:
            return False  # never seen, or removed already: nothing to delete
        return True
    before = irm.version
    irm.upsert_node(node_id, IrmNodeType.DROPPED_RADIO, position, label=radio_id)
    return irm.version != before


def split_delta(delta: IrmDelta, max_records: int) -> list[IrmDelta]:
    """
    Cut a delta into parts of at most max_records records (nodes first), same versions.

    Merging is per record, so the parts can be merged in any order, and an edge that arrives
    before its nodes simply starts working when they do.
    """
    if max_records < 1:
        raise CommsModelError(f'max_records = {max_records} must be >= 1')
    records: list[IrmNode | IrmEdge] = [*delta.nodes, *delta.edges]
    parts = []
    for start in range(0, len(records), max_records):
        chunk = records[start:start + max_records]
        parts.append(IrmDelta(delta.origin, delta.from_version, delta.to_version,
                              tuple(r for r in chunk if isinstance(r, IrmNode)),
                              tuple(r for r in chunk if isinstance(r, IrmEdge))))
    return parts


class _SpatialIndex:
    """One integer slot per node id ever seen, with live positions for nearest lookups."""

    def __init__(self) -> None:
        self.slot: dict[NodeId, int] = {}
        self.ids: list[NodeId] = []
        self._pos = np.full((64, 3), np.nan)

    def slot_for(self, node_id: NodeId) -> int:
        slot = self.slot.get(node_id)
        if slot is None:
            slot = len(self.ids)
            if slot == len(self._pos):
                grown = np.full((2 * len(self._pos), 3), np.nan)
                grown[:slot] = self._pos
                self._pos = grown
            self.slot[node_id] = slot
            self.ids.append(node_id)
        return slot

    def set(self, node_id: NodeId, position: Position) -> None:
        self._pos[self.slot_for(node_id)] = position

    def remove(self, node_id: NodeId) -> None:
        slot = self.slot.get(node_id)
        if slot is not None:
            self._pos[slot] = np.nan

    def within(self, position: Position, radius_m: float) -> list[int]:
        """Return the live slots within radius_m of a position."""
        n = len(self.ids)
        if n == 0:
            return []
        d2 = ((self._pos[:n] - np.asarray(position)) ** 2).sum(axis=1)
        with np.errstate(invalid='ignore'):
            return [int(k) for k in np.flatnonzero(d2 <= radius_m * radius_m)]

    def nearest(self, position: Position, count: int, radius_m: float) -> dict[int, float]:
        """Return up to `count` live slots within radius (at least the nearest) -> distance."""
        n = len(self.ids)
        if n == 0:
            return {}
        d = np.sqrt(((self._pos[:n] - np.asarray(position)) ** 2).sum(axis=1))
        d = np.where(np.isnan(d), np.inf, d)
        count = min(count, n)
        candidates = np.argpartition(d, count - 1)[:count]
        candidates = candidates[np.argsort(d[candidates])]
        out: dict[int, float] = {}
        for k in candidates:
            if math.isinf(d[k]) or (out and d[k] > radius_m):
                break
            out[int(k)] = float(d[k])
        return out


def _same_content(node: IrmNode, kind: IrmNodeType, position: Position, snr_db: float,
                  label: str) -> bool:
    same_snr = node.snr_db == snr_db or (math.isnan(node.snr_db) and math.isnan(snr_db))
    return node.type is kind and node.position == position and same_snr and node.label == label


def _check_stamp(stamp_ns: int, what: str) -> None:
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, int) or stamp_ns < 0:
        raise CommsModelError(f'{what} stamp_ns = {stamp_ns!r} must be an integer >= 0')
