"""
The mesh of base, robots and dropped radios, and each robot's bottleneck SNR to base.

The graph (networkx) is the record: nodes carry kind, position and radio parameters, edges carry
measured SNRs with their stamps. Answering "how good is my route to base" for every robot on
every tick must stay in milliseconds on a 500-radio mesh, so the predicted SNR of every pair is
kept in a dense numpy matrix that is patched row by row when a node moves, and the widest path
tree from base is computed on that matrix (a dense Prim/Dijkstra, O(n^2) vectorized).

An edge's SNR is the measured value while it is fresh, else the prediction; a link's predicted
SNR is the worse of its two directions, Tx(i) - PL(d) - noise(j) and Tx(j) - PL(d) - noise(i),
because a route needs both (data one way, acknowledgements the other).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
import enum
import math
from typing import Callable, Iterable, Sequence

import networkx as nx
import numpy as np
from numpy.typing import ArrayLike, NDArray

from achord_comms_model.errors import CommsModelError, UnknownNodeError, UnknownNodeTypeError
from achord_comms_model.geometry import as_position, as_positions, Position
from achord_comms_model.propagation import (DEFAULT_NOISE_DBM, DEFAULT_TX_POWER_DBM,
                                            PathLossModel)

HYPOTHETICAL_ID = '?'


class MeshNodeKind(enum.IntEnum):
    """Values equal achord_msgs/MeshNodeState.KIND_*."""

    BASE = 1
    ROBOT = 2
    RADIO = 3

    @classmethod
    def parse(cls, value: 'int | str | MeshNodeKind') -> 'MeshNodeKind':
        """Read a kind from its number or name; anything else is UnknownNodeTypeError."""
        try:
            if isinstance(value, str):
                return cls[value.strip().upper()]
            return cls(int(value))
        except (KeyError, ValueError):
            allowed = ', '.join(f'{m.name.lower()}={m.value}' for m in cls)
            raise UnknownNodeTypeError(
                f'unknown mesh node kind {value!r} (expected one of: {allowed})') from None


@dataclass(frozen=True)
class MeshConfig:
    """How the mesh turns positions and measurements into link SNRs."""

    model: PathLossModel = PathLossModel()
    # A measured SNR older than this falls back to the prediction, in seconds.
    fresh_for_s: float = 5.0
    # Whether robots forward traffic for others (they carry mesh radios in the field system).
    robots_relay: bool = True
    default_tx_power_dbm: float = DEFAULT_TX_POWER_DBM
    default_noise_dbm: float = DEFAULT_NOISE_DBM

    def __post_init__(self) -> None:
        if not (self.fresh_for_s >= 0 and math.isfinite(self.fresh_for_s)):
            raise CommsModelError(f'fresh_for_s = {self.fresh_for_s} must be finite and >= 0')
        for name in ('default_tx_power_dbm', 'default_noise_dbm'):
            if not math.isfinite(getattr(self, name)):
                raise CommsModelError(f'{name} = {getattr(self, name)} must be finite')


@dataclass(frozen=True)
class MeshNode:
    """One member of the mesh."""

    id: str
    kind: MeshNodeKind
    position: Position
    tx_power_dbm: float
    noise_dbm: float


@dataclass(frozen=True)
class Route:
    """The best route from a node to base and its weakest link."""

    node_id: str
    # Weakest link SNR on the route, in dB (inf for the base itself, -inf without a route).
    snr_db: float
    # Node ids from node_id to the base, inclusive (empty without a route).
    path: tuple[str, ...]
    # SNR of each hop path[k] -> path[k + 1], in dB.
    link_snr_db: tuple[float, ...]
    # Whether each hop's SNR was measured (fresh) rather than predicted.
    link_measured: tuple[bool, ...]

    @property
    def reachable(self) -> bool:
        """Return whether any route to base exists."""
        return bool(self.path)


class Mesh:
    """Base, robots and radios with their links; answers bottleneck SNR to base."""

    def __init__(self, config: MeshConfig = MeshConfig(), *,
                 now: Callable[[], float]) -> None:
        self.config = config
        self._now = now
        self._graph = nx.Graph()
        self.counters: Counter[str] = Counter()
        # Bumped whenever the base or a radio appears, moves or goes: maps depend on these only.
        self.infrastructure_version = 0
        self._ids: list[str] = []
        self._index: dict[str, int] = {}
        self._pos = np.zeros((0, 3))
        self._budget_tx = np.zeros(0)
        self._noise = np.zeros(0)
        self._relay = np.zeros(0, dtype=bool)
        self._predicted = np.zeros((0, 0))
        self._layout_stale = True
        self._dirty_rows: set[int] = set()

    # ----------------------------------------------------------------- membership
    def set_node(self, node_id: str, kind: 'MeshNodeKind | int | str',
                 position: Sequence[float], *, tx_power_dbm: float | None = None,
                 noise_dbm: float | None = None) -> MeshNode:
        """Add a node or update its position/radio parameters (NaN/None: the defaults)."""
        if not node_id:
            raise CommsModelError('mesh node id must not be empty')
        kind = MeshNodeKind.parse(kind)
        pos = as_position(position, what=f"position of '{node_id}'")
        tx = _or_default(tx_power_dbm, self.config.default_tx_power_dbm, 'tx_power_dbm')
        noise = _or_default(noise_dbm, self.config.default_noise_dbm, 'noise_dbm')
        if kind is MeshNodeKind.BASE:
            other = self.base_id
            if other is not None and other != node_id:
                raise CommsModelError(
                    f"mesh already has base '{other}'; remove it before adding '{node_id}'")
        node = MeshNode(node_id, kind, pos, tx, noise)
        old = self._graph.nodes[node_id]['node'] if node_id in self._graph else None
        if old == node:
            return node
        self._graph.add_node(node_id, node=node)
        if old is None and not self._layout_stale:
            self._append_row(node)
        elif old is None or old.kind != kind:
            self._layout_stale = True
        elif not self._layout_stale:
            row = self._index[node_id]
            self._pos[row] = pos
            self._budget_tx[row] = tx
            self._noise[row] = noise
            self._dirty_rows.add(row)
        if kind is not MeshNodeKind.ROBOT or (old is not None and old.kind is not kind):
            self.infrastructure_version += 1
        return node

    def remove_node(self, node_id: str) -> None:
        """Remove a node and its measured links."""
        if node_id not in self._graph:
            raise UnknownNodeError(f"mesh has no node '{node_id}'")
        if self._graph.nodes[node_id]['node'].kind is not MeshNodeKind.ROBOT:
            self.infrastructure_version += 1
        self._graph.remove_node(node_id)
        if self._layout_stale:
            return
        # Drop the node's row and column instead of rebuilding the whole matrix.
        row = self._index[node_id]
        del self._ids[row]
        self._index = {other: k for k, other in enumerate(self._ids)}
        self._pos = np.delete(self._pos, row, axis=0)
        self._budget_tx = np.delete(self._budget_tx, row)
        self._noise = np.delete(self._noise, row)
        self._relay = np.delete(self._relay, row)
        keep = np.arange(len(self._ids) + 1) != row
        self._predicted = self._predicted[np.ix_(keep, keep)]
        self._dirty_rows = {k - (k > row) for k in self._dirty_rows if k != row}

    def node(self, node_id: str) -> MeshNode:
        """Return one node, or raise UnknownNodeError."""
        try:
            return self._graph.nodes[node_id]['node']
        except KeyError:
            raise UnknownNodeError(f"mesh has no node '{node_id}'") from None

    def nodes(self, kind: MeshNodeKind | None = None) -> list[MeshNode]:
        """Return the nodes, optionally of one kind, in insertion order."""
        all_nodes = [data['node'] for _, data in self._graph.nodes(data=True)]
        return [n for n in all_nodes if kind is None or n.kind is kind]

    @property
    def base_id(self) -> str | None:
        """Return the base station's id, if the mesh has one."""
        for node in self.nodes(MeshNodeKind.BASE):
            return node.id
        return None

    # ----------------------------------------------------------------- measurements
    def report_link(self, a: str, b: str, snr_db: float, stamp_s: float) -> None:
        """Record a measured SNR between two known nodes (NaN means not measured)."""
        for node_id in (a, b):
            if node_id not in self._graph:
                self.counters['link_rejected_unknown_node'] += 1
                raise UnknownNodeError(f"link {a}-{b}: mesh has no node '{node_id}'")
        if a == b:
            self.counters['link_rejected_self'] += 1
            raise CommsModelError(f"link {a}-{b} joins a node to itself")
        if not (math.isfinite(snr_db) and math.isfinite(stamp_s)):
            self.counters['link_rejected_not_finite'] += 1
            raise CommsModelError(f'link {a}-{b}: snr_db = {snr_db}, stamp_s = {stamp_s} '
                                  'must be finite')
        self._graph.add_edge(a, b, snr_db=float(snr_db), stamp_s=float(stamp_s))
        self.counters['link_measurements'] += 1

    def report_no_link(self, node: str, heard: set[str], stamp_s: float) -> int:
        """
        Record that `node`'s radio hears no known node outside `heard` (its neighbour table).

        A radio's neighbour table is complete: a member it does not list is not in range,
        whatever the model predicts from distance (a corner, rock). Those pairs are measured
        as no link (-inf) until fresher news. Returns how many pairs were marked.
        """
        if node not in self._graph:
            self.counters['no_link_rejected_unknown_node'] += 1
            raise UnknownNodeError(f"neighbour table of '{node}': mesh has no such node")
        if not math.isfinite(stamp_s):
            raise CommsModelError(f'neighbour table of {node}: stamp_s = {stamp_s} must be finite')
        marked = 0
        for other in list(self._graph.nodes):
            if other != node and other not in heard:
                self._graph.add_edge(node, other, snr_db=-math.inf, stamp_s=float(stamp_s))
                marked += 1
        self.counters['links_measured_absent'] += marked
        return marked

    def link_snr(self, a: str, b: str) -> tuple[float, bool]:
        """Return (SNR in dB, measured?) of the link between two nodes."""
        self._refresh()
        measured = self._fresh_measurement(a, b)
        if measured is not None:
            return measured, True
        return float(self._predicted[self._row(a), self._row(b)]), False

    def predicted_link_snr(self, a: str, b: str) -> float:
        """Return the model's SNR of a link in dB, ignoring measurements."""
        self._refresh()
        return float(self._predicted[self._row(a), self._row(b)])

    # ----------------------------------------------------------------- routes
    def routes(self, node_ids: Iterable[str] | None = None) -> dict[str, Route]:
        """Return the best route to base of the given nodes (default: every robot)."""
        tree = self._widest_tree()
        if node_ids is None:
            node_ids = [n.id for n in self.nodes(MeshNodeKind.ROBOT)]
        return {node_id: tree.route(self._row(node_id)) for node_id in node_ids}

    def route(self, node_id: str) -> Route:
        """Return the best route to base of one node."""
        return self.routes([node_id])[node_id]

    def route_at(self, position: Sequence[float], *, tx_power_dbm: float | None = None,
                 noise_dbm: float | None = None) -> Route:
        """Return the route a radio at a hypothetical position would have (first hop predicted)."""
        return self.routes_at([as_position(position)], tx_power_dbm=tx_power_dbm,
                              noise_dbm=noise_dbm)[0]

    def routes_at(self, positions: ArrayLike, *, tx_power_dbm: float | None = None,
                  noise_dbm: float | None = None) -> list[Route]:
        """Return the routes of many hypothetical positions (one widest-path tree for all)."""
        pos = as_positions(positions)
        tx, noise = self._radio(tx_power_dbm, noise_dbm)
        tree = self._widest_tree()
        snr, via, first_hop = self._through_best_relay(tree, pos, tx, noise)
        routes = []
        for k in range(len(pos)):
            if via[k] < 0:
                routes.append(Route(HYPOTHETICAL_ID, -math.inf, (), (), ()))
                continue
            upstream = tree.route(int(via[k]))
            routes.append(Route(HYPOTHETICAL_ID, float(snr[k]),
                                (HYPOTHETICAL_ID,) + upstream.path,
                                (float(first_hop[k]),) + upstream.link_snr_db,
                                (False,) + upstream.link_measured))
        return routes

    def bottleneck_at(self, positions: ArrayLike, *, tx_power_dbm: float | None = None,
                      noise_dbm: float | None = None
                      ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Return (bottleneck SNR, row of the first relay) for many hypothetical positions."""
        pos = as_positions(positions)
        tx, noise = self._radio(tx_power_dbm, noise_dbm)
        snr, via, _ = self._through_best_relay(self._widest_tree(), pos, tx, noise)
        return snr, via

    def _through_best_relay(self, tree: '_WidestTree', pos: NDArray[np.float64], tx: float,
                            noise: float) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                                   NDArray[np.float64]]:
        """Best over relays r of min(bottleneck(r), snr(r, p)), vectorized over positions."""
        relays = np.flatnonzero(tree.relay_value > -np.inf)
        if relays.size == 0:
            empty = np.full(len(pos), -np.inf)
            return empty, np.full(len(pos), -1, dtype=np.int64), empty.copy()
        d2 = ((pos[:, None, :] - self._pos[None, relays, :]) ** 2).sum(axis=2)
        budget = np.minimum(self._budget_tx[relays] - noise, tx - self._noise[relays])
        link = budget[None, :] - self.config.model.path_loss_from_squared_db(d2)
        value = np.minimum(link, tree.relay_value[relays][None, :])
        best = value.argmax(axis=1)
        rows = np.arange(len(pos))
        return value[rows, best], relays[best].astype(np.int64), link[rows, best]

    def _radio(self, tx_power_dbm: float | None, noise_dbm: float | None) -> tuple[float, float]:
        return (_or_default(tx_power_dbm, self.config.default_tx_power_dbm, 'tx_power_dbm'),
                _or_default(noise_dbm, self.config.default_noise_dbm, 'noise_dbm'))

    def relay_bottlenecks(self, *, infrastructure_only: bool = True
                          ) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                     NDArray[np.float64], NDArray[np.float64]]:
        """
        Return (positions, bottleneck dB, tx dBm, noise dBm) of the relays.

        What a connectivity map needs: the best any new point can do through each relay.
        infrastructure_only keeps base and radios and ignores relaying through robots, so the
        map changes only when radios do.
        """
        tree = self._widest_tree(robots_relay=False if infrastructure_only else None)
        rows = np.flatnonzero(tree.relay_value > -np.inf)
        return (self._pos[rows].copy(), tree.relay_value[rows].copy(),
                self._budget_tx[rows].copy(), self._noise[rows].copy())

    def effective_graph(self) -> nx.Graph:
        """Return a networkx graph of every pair with its effective SNR (for checks and tools)."""
        self._refresh()
        graph = nx.Graph()
        for node in self.nodes():
            graph.add_node(node.id, node=node)
        for i, a in enumerate(self._ids):
            for j in range(i + 1, len(self._ids)):
                snr, measured = self.link_snr(a, self._ids[j])
                graph.add_edge(a, self._ids[j], snr_db=snr, measured=measured)
        return graph

    # ----------------------------------------------------------------- internals
    def _row(self, node_id: str) -> int:
        self._refresh()
        try:
            return self._index[node_id]
        except KeyError:
            raise UnknownNodeError(f"mesh has no node '{node_id}'") from None

    def _fresh_measurement(self, a: str, b: str) -> float | None:
        data = self._graph.get_edge_data(a, b)
        if data is None or self._now() - data['stamp_s'] > self.config.fresh_for_s:
            return None
        return data['snr_db']

    def _refresh(self) -> None:
        """Bring the dense predicted-SNR matrix up to date with the graph."""
        if self._layout_stale:
            nodes = self.nodes()
            self._ids = [n.id for n in nodes]
            self._index = {node_id: k for k, node_id in enumerate(self._ids)}
            self._pos = np.array([n.position for n in nodes], dtype=np.float64).reshape(-1, 3)
            self._budget_tx = np.array([n.tx_power_dbm for n in nodes], dtype=np.float64)
            self._noise = np.array([n.noise_dbm for n in nodes], dtype=np.float64)
            relay_kinds = {MeshNodeKind.BASE, MeshNodeKind.RADIO}
            if self.config.robots_relay:
                relay_kinds.add(MeshNodeKind.ROBOT)
            self._relay = np.array([n.kind in relay_kinds for n in nodes], dtype=bool)
            self._predicted = self._pair_snr(np.arange(len(nodes)))
            self._layout_stale = False
            self._dirty_rows.clear()
            self.counters['matrix_rebuilds'] += 1
        elif self._dirty_rows:
            rows = np.fromiter(self._dirty_rows, dtype=np.int64)
            block = self._pair_snr(rows)
            self._predicted[rows, :] = block
            self._predicted[:, rows] = block.T
            self._dirty_rows.clear()
            self.counters['matrix_row_updates'] += len(rows)

    def _append_row(self, node: MeshNode) -> None:
        """Grow the dense arrays by one node (a radio drop must not rebuild everything)."""
        row = len(self._ids)
        self._ids.append(node.id)
        self._index[node.id] = row
        self._pos = np.vstack([self._pos, np.asarray(node.position)[None, :]])
        self._budget_tx = np.append(self._budget_tx, node.tx_power_dbm)
        self._noise = np.append(self._noise, node.noise_dbm)
        relays = node.kind is not MeshNodeKind.ROBOT or self.config.robots_relay
        self._relay = np.append(self._relay, relays)
        grown = np.empty((row + 1, row + 1))
        grown[:row, :row] = self._predicted
        self._predicted = grown
        self._dirty_rows.add(row)

    def _pair_snr(self, rows: NDArray[np.int64]) -> NDArray[np.float64]:
        """Return the predicted link SNR of the given rows against every node (-inf on self)."""
        d2 = ((self._pos[rows, None, :] - self._pos[None, :, :]) ** 2).sum(axis=2)
        budget = np.minimum(self._budget_tx[rows, None] - self._noise[None, :],
                            self._budget_tx[None, :] - self._noise[rows, None])
        snr = budget - self.config.model.path_loss_from_squared_db(d2)
        snr[np.arange(len(rows)), rows] = -np.inf
        return snr

    def _effective_matrix(self) -> tuple[NDArray[np.float64], set[tuple[int, int]]]:
        """Return the predicted matrix with fresh measurements over it, and those pairs."""
        matrix = self._predicted
        oldest = self._now() - self.config.fresh_for_s
        fresh = [(a, b, data['snr_db']) for a, b, data in self._graph.edges(data=True)
                 if data['stamp_s'] >= oldest]
        measured: set[tuple[int, int]] = set()
        if fresh:
            matrix = matrix.copy()
            for a, b, snr in fresh:
                i, j = self._index[a], self._index[b]
                matrix[i, j] = matrix[j, i] = snr
                measured.update(((i, j), (j, i)))
        return matrix, measured

    def _widest_tree(self, *, robots_relay: bool | None = None) -> '_WidestTree':
        self._refresh()
        relay = self._relay
        if robots_relay is False:
            relay = self._relay & np.array(
                [self._graph.nodes[i]['node'].kind is not MeshNodeKind.ROBOT for i in self._ids],
                dtype=bool)
        matrix, measured = self._effective_matrix()
        base = self.base_id
        n = len(self._ids)
        if base is None:
            self.counters['routes_without_base'] += 1
            best, parent = np.full(n, -np.inf), np.full(n, -1, dtype=np.int64)
        else:
            best, parent = widest_path_tree(matrix, self._index[base], relay)
        relay_value = np.where(relay, best, -np.inf)
        return _WidestTree(self._ids, matrix, measured, best, parent, relay_value)


class _WidestTree:
    """The widest-path tree from base on one snapshot of the effective link matrix."""

    def __init__(self, ids: list[str], matrix: NDArray[np.float64],
                 measured: set[tuple[int, int]], best: NDArray[np.float64],
                 parent: NDArray[np.int64], relay_value: NDArray[np.float64]) -> None:
        self.ids = ids
        self.matrix = matrix
        self.measured = measured
        self.best = best
        self.parent = parent
        # Bottleneck of each node that can forward traffic (-inf for those that cannot).
        self.relay_value = relay_value

    def route(self, row: int) -> Route:
        node_id = self.ids[row]
        width = float(self.best[row])
        if not width > -np.inf:
            return Route(node_id, -math.inf, (), (), ())
        path, snrs, measured = [node_id], [], []
        while self.parent[row] >= 0:
            up = int(self.parent[row])
            snrs.append(float(self.matrix[row, up]))
            measured.append((row, up) in self.measured)
            path.append(self.ids[up])
            row = up
        return Route(node_id, width, tuple(path), tuple(snrs), tuple(measured))


def widest_path_tree(matrix: NDArray[np.float64], source: int,
                     relay: NDArray[np.bool_] | None = None
                     ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """
    Return (bottleneck to source, parent row) of every node on a dense SNR matrix.

    Dijkstra with (max, min) in place of (min, +): each step settles the unsettled node with
    the widest known route and relaxes its row in one vectorized step. Nodes with
    relay[k] False are reached but never forwarded through. Unreachable: -inf and parent -1.
    The source's bottleneck is +inf.
    """
    n = matrix.shape[0]
    if relay is None:
        relay = np.ones(n, dtype=bool)
    best = np.full(n, -np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    key = np.full(n, -np.inf)
    settled = np.zeros(n, dtype=bool)
    key[source] = np.inf
    for _ in range(n):
        u = int(key.argmax())
        width = key[u]
        if width == -np.inf:
            break
        best[u] = width
        settled[u] = True
        key[u] = -np.inf
        if not relay[u] and u != source:
            continue
        candidate = np.minimum(matrix[u], width)
        better = (candidate > key) & ~settled
        key[better] = candidate[better]
        parent[better] = u
    return best, parent


def _or_default(value: float | None, default: float, name: str) -> float:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return default
    if not math.isfinite(value):
        raise CommsModelError(f'{name} = {value} must be finite (or NaN for the default)')
    return float(value)
