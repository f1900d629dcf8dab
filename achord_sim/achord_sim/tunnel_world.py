"""
The simulated site: a network of tunnels with junctions and branches, loaded from YAML.

Everything that depends on the rock lives here, so motion, perception and the radio channel
agree on it: where a point lies on the network (`project`), the shortest drive between two
points (`path`), whether two points see each other (`line_of_sight`) and the SNR of a radio
link between them (`snr_db`: log-distance path loss, plus a penalty when the straight line
leaves the tunnels, i.e. rock lies between the radios). No rclpy.

World file::

    name: compact
    base: [0.0, 1.0]          # the base station; must lie inside a tunnel
    tunnel_width_m: 4.0
    nodes: {portal: [0, 0], j1: [40, 0], ...}
    edges: [[portal, j1], ...]
    start: portal             # where robots start, next to the base
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import pathlib
from typing import Any, Mapping, Sequence

from achord_sim.radio_channel import ChannelModel
import networkx as nx
import numpy as np
import yaml

Point = tuple[float, float]

DEFAULT_FRONTIER_STEP_M = 10.0
DEFAULT_NLOS_PENALTY_DB = 30.0
LOS_SAMPLE_STEP_M = 1.0
_EPS = 1e-9


class WorldFileError(ValueError):
    """A world file cannot be read or describes no usable tunnel network."""


@dataclass(frozen=True)
class Place:
    """Where a point lies on the network: on edge `edge` at `along_m` from its first node."""

    edge: int
    along_m: float
    point: Point
    # Distance from the given point to the network, in m.
    offset_m: float


@dataclass(frozen=True)
class Edge:
    """One tunnel between two nodes, with its perception waypoints (ends included)."""

    a: str
    b: str
    length_m: float
    # Distances from node a of the subdivision waypoints, 0 and length_m included.
    stations_m: tuple[float, ...]


class TunnelWorld:
    """A validated tunnel network and the geometry and radio queries built on it."""

    def __init__(self, *, name: str, base: Point, tunnel_width_m: float,
                 nodes: Mapping[str, Point], edges: Sequence[tuple[str, str]], start: str,
                 frontier_step_m: float = DEFAULT_FRONTIER_STEP_M,
                 nlos_penalty_db: float = DEFAULT_NLOS_PENALTY_DB,
                 channel: ChannelModel = ChannelModel(), source: str = '<world>') -> None:
        """Validate the network; errors name `source` (the file) and the bad entry."""
        def fail(message: str) -> WorldFileError:
            return WorldFileError(f'{source}: {message}')

        if not (math.isfinite(tunnel_width_m) and tunnel_width_m > 0):
            raise fail(f'tunnel_width_m = {tunnel_width_m} must be > 0')
        if not (math.isfinite(frontier_step_m) and frontier_step_m > 0):
            raise fail(f'frontier_step_m = {frontier_step_m} must be > 0')
        if not nodes:
            raise fail('nodes: at least one node is needed')
        if start not in nodes:
            raise fail(f"start: unknown node '{start}'")
        self.name = name
        self.base: Point = (float(base[0]), float(base[1]))
        self.tunnel_width_m = float(tunnel_width_m)
        self.frontier_step_m = float(frontier_step_m)
        self.nlos_penalty_db = float(nlos_penalty_db)
        self.channel = channel
        self.nodes: dict[str, Point] = {k: (float(v[0]), float(v[1])) for k, v in nodes.items()}
        self.start_node = start
        self.graph = nx.Graph()
        self.graph.add_nodes_from(self.nodes)
        self.edges: list[Edge] = []
        seen: set[frozenset[str]] = set()
        for index, (a, b) in enumerate(edges):
            where = f'edges[{index}] [{a}, {b}]'
            for end in (a, b):
                if end not in self.nodes:
                    raise fail(f"{where}: unknown node '{end}'")
            key = frozenset((a, b))
            if key in seen:
                raise fail(f'{where}: duplicate edge')
            seen.add(key)
            length = math.dist(self.nodes[a], self.nodes[b])
            if length < _EPS:
                raise fail(f'{where}: zero-length edge')
            steps = max(1, math.ceil(length / self.frontier_step_m - 1e-9))
            stations = tuple(length * i / steps for i in range(steps + 1))
            self.edges.append(Edge(a, b, length, stations))
            self.graph.add_edge(a, b, weight=length, index=index)
        if len(self.nodes) > 1 and not nx.is_connected(self.graph):
            parts = sorted(sorted(c) for c in nx.connected_components(self.graph))
            raise fail('the tunnel graph is disconnected: ' + ' | '.join(
                ', '.join(part) for part in parts))
        if len(self.nodes) == 1:
            raise fail('edges: at least one edge is needed')
        self._segments = np.array([[self.nodes[e.a], self.nodes[e.b]] for e in self.edges],
                                  dtype=float)
        self._seg_a = self._segments[:, 0]
        self._seg_d = self._segments[:, 1] - self._seg_a
        self._seg_dd = (self._seg_d * self._seg_d).sum(axis=1)
        self._half2 = (self.tunnel_width_m / 2 + _EPS) ** 2
        self._plain_segments = [((float(a[0]), float(a[1])), (float(d[0]), float(d[1])),
                                 float(dd)) for a, d, dd in zip(self._seg_a, self._seg_d,
                                                                self._seg_dd)]
        self._box_lo = self._segments.min(axis=1) - self.tunnel_width_m / 2
        self._box_hi = self._segments.max(axis=1) + self.tunnel_width_m / 2
        if self.project(self.base).offset_m > self.tunnel_width_m / 2 + _EPS:
            raise fail(f'base {list(self.base)} is outside the tunnels (more than '
                       f'tunnel_width_m / 2 = {self.tunnel_width_m / 2} m from every edge)')

    @property
    def start(self) -> Point:
        """Return where robots start."""
        return self.nodes[self.start_node]

    @property
    def length_m(self) -> float:
        """Return the total length of tunnel, in m."""
        return sum(e.length_m for e in self.edges)

    def degree(self, node: str) -> int:
        """Return how many tunnels meet at a node."""
        return int(self.graph.degree[node])

    def point_on(self, edge: int, along_m: float) -> Point:
        """Return the point along_m from the first node of an edge."""
        e = self.edges[edge]
        (ax, ay), (bx, by) = self.nodes[e.a], self.nodes[e.b]
        f = min(1.0, max(0.0, along_m / e.length_m))
        return (ax + f * (bx - ax), ay + f * (by - ay))

    def project(self, point: Point) -> Place:
        """Return the nearest place on the network (ties: the first edge in the file)."""
        p = np.asarray(point, dtype=float)
        a, b = self._segments[:, 0], self._segments[:, 1]
        d = b - a
        t = np.clip(np.einsum('ij,ij->i', p - a, d) / np.einsum('ij,ij->i', d, d), 0.0, 1.0)
        nearest = a + t[:, None] * d
        dist = np.hypot(*(nearest - p).T)
        i = int(np.argmin(dist))
        return Place(i, float(t[i] * self.edges[i].length_m),
                     (float(nearest[i][0]), float(nearest[i][1])), float(dist[i]))

    def path(self, from_point: Point, to_point: Point) -> list[Point]:
        """
        Return the shortest drive along the tunnels, both ends projected onto the network.

        The list starts at the projection of from_point and ends at that of to_point, with
        every node passed in between; one point when both project to the same place.
        """
        src, dst = self.project(from_point), self.project(to_point)
        if src.edge == dst.edge:
            direct = abs(src.along_m - dst.along_m)
        else:
            direct = math.inf
        best, route = direct, [src.point, dst.point]
        e_src, e_dst = self.edges[src.edge], self.edges[dst.edge]
        lengths = self._lengths_from(e_src.a), self._lengths_from(e_src.b)
        src_ends = ((e_src.a, src.along_m, lengths[0]),
                    (e_src.b, e_src.length_m - src.along_m, lengths[1]))
        dst_ends = ((e_dst.a, dst.along_m), (e_dst.b, e_dst.length_m - dst.along_m))
        for u, to_u, table in src_ends:
            for v, from_v in dst_ends:
                total = to_u + table[v] + from_v
                if total < best - _EPS:
                    best = total
                    nodes = nx.dijkstra_path(self.graph, u, v)
                    route = [src.point] + [self.nodes[n] for n in nodes] + [dst.point]
        return _dedupe(route)

    @functools.lru_cache(maxsize=256)
    def _lengths_from(self, node: str) -> dict[str, float]:
        return nx.single_source_dijkstra_path_length(self.graph, node)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Return, per point (n x 2), whether it lies within a tunnel (half the width)."""
        return self._capsules(points).any(axis=1)

    def _capsules(self, points: np.ndarray, edges: np.ndarray | None = None) -> np.ndarray:
        """Return, per point (n x 2) and edge (all or the masked), whether it is in the tunnel."""
        a, d, dd = self._seg_a, self._seg_d, self._seg_dd
        if edges is not None:
            a, d, dd = a[edges], d[edges], dd[edges]
        rel = points[:, None, :] - a[None, :, :]
        t = np.clip((rel * d).sum(axis=2) / dd, 0.0, 1.0)
        off = rel - t[:, :, None] * d
        return (off * off).sum(axis=2) <= self._half2

    def _tunnels_holding(self, p: Point) -> set[int]:
        """Return the edges whose tunnel holds p (plain Python: cheaper than numpy for one)."""
        out = set()
        px, py = p
        for i, ((ax, ay), (dx, dy), dd) in enumerate(self._plain_segments):
            t = min(1.0, max(0.0, ((px - ax) * dx + (py - ay) * dy) / dd))
            ox, oy = px - ax - t * dx, py - ay - t * dy
            if ox * ox + oy * oy <= self._half2:
                out.add(i)
        return out

    def line_of_sight(self, a: Point, b: Point) -> bool:
        """Return whether the straight segment a-b stays inside the tunnels (sampled at 1 m)."""
        # Rounded to the micrometre: the cache then serves radios and the base, which stay put.
        return self._los(_key(a), _key(b))

    @functools.lru_cache(maxsize=65536)
    def _los(self, a: Point, b: Point) -> bool:
        # A tunnel (a capsule round its edge) is convex: two points inside the same one see
        # each other, whatever the sampling would say. That settles most pairs at once.
        in_a, in_b = self._tunnels_holding(a), self._tunnels_holding(b)
        if in_a & in_b:
            return True
        if not (in_a and in_b):
            return False
        # Only tunnels whose bounding box meets the segment's can hold its samples; a coarse
        # pass over every 8th sample finds most rock before the full pass (same samples).
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        near = (self._box_lo <= hi).all(axis=1) & (self._box_hi >= lo).all(axis=1)
        n = max(1, math.ceil(math.dist(a, b) / LOS_SAMPLE_STEP_M))
        f = (np.arange(n + 1, dtype=float) / n)[:, None]
        samples = np.asarray(a) + f * (np.asarray(b) - np.asarray(a))
        if not self._capsules(samples[::8], near).any(axis=1).all():
            return False
        return bool(self._capsules(samples, near).any(axis=1).all())

    def snr_db(self, a: Point, b: Point) -> float:
        """
        Return the SNR of a radio link between a and b, in dB (NLOS: minus the penalty).

        When the path loss alone already leaves no link (SNR <= 0 dB) that value is returned
        without the line-of-sight test: rock cannot make a dead link deader, and the test is
        the costly part of the mesh snapshot every world update.
        """
        # The channel's path-loss model, written out: this runs for every pair of mesh members
        # at every world update, and the array version costs ten times as much per call.
        model, channel = self.channel.path_loss, self.channel
        ratio = max(math.dist(a, b), model.reference_distance_m) / model.reference_distance_m
        loss = model.reference_loss_db + model.db_per_decade * math.log10(ratio)
        snr = channel.tx_power_dbm - loss - channel.noise_dbm
        if snr <= 0.0:
            return snr
        return snr if self.line_of_sight(a, b) else snr - self.nlos_penalty_db

    def waypoint(self, edge: int, station: int) -> Point:
        """Return one perception waypoint of an edge (station 0 is node a)."""
        return self.point_on(edge, self.edges[edge].stations_m[station])

    def waypoints(self) -> list[Point]:
        """Return every perception waypoint once (nodes included)."""
        out: dict[Point, None] = {}
        for index, edge in enumerate(self.edges):
            for station in range(len(edge.stations_m)):
                out[_key(self.waypoint(index, station))] = None
        return list(out)


class _StrictLoader(yaml.SafeLoader):
    """A safe loader that refuses a key written twice (YAML would keep the last silently)."""

    def construct_mapping(self, node: Any, deep: bool = False) -> Any:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r}', key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def _key(point: Sequence[float]) -> Point:
    return (round(float(point[0]), 6), round(float(point[1]), 6))


def _dedupe(points: list[Point]) -> list[Point]:
    out = [points[0]]
    for p in points[1:]:
        if math.dist(p, out[-1]) > 1e-6:
            out.append(p)
    return out


def load_world(path: str | pathlib.Path, *,
               frontier_step_m: float = DEFAULT_FRONTIER_STEP_M,
               nlos_penalty_db: float = DEFAULT_NLOS_PENALTY_DB,
               channel: ChannelModel = ChannelModel()) -> TunnelWorld:
    """Read and validate a world file; WorldFileError names the file and the bad entry."""
    source = str(path)
    try:
        doc = yaml.load(pathlib.Path(path).read_text(encoding='utf-8'), _StrictLoader)
    except OSError as error:
        raise WorldFileError(f'{source}: cannot read: {error.strerror or error}') from None
    except yaml.YAMLError as error:
        raise WorldFileError(f'{source}: not valid YAML: {error}') from None
    return world_from_dict(doc, source=source, frontier_step_m=frontier_step_m,
                           nlos_penalty_db=nlos_penalty_db, channel=channel)


def world_from_dict(doc: Any, *, source: str = '<world>',
                    frontier_step_m: float = DEFAULT_FRONTIER_STEP_M,
                    nlos_penalty_db: float = DEFAULT_NLOS_PENALTY_DB,
                    channel: ChannelModel = ChannelModel()) -> TunnelWorld:
    """Build a world from the parsed YAML document (see the module docstring)."""
    def fail(message: str) -> WorldFileError:
        return WorldFileError(f'{source}: {message}')

    if not isinstance(doc, dict):
        raise fail('expected a mapping with name, base, tunnel_width_m, nodes, edges, start')
    known = {'name', 'base', 'tunnel_width_m', 'nodes', 'edges', 'start'}
    for key in ('base', 'tunnel_width_m', 'nodes', 'edges', 'start'):
        if key not in doc:
            raise fail(f"missing '{key}'")
    unknown = sorted(set(doc) - known)
    if unknown:
        raise fail(f"unknown key '{unknown[0]}' (known: {', '.join(sorted(known))})")
    nodes_doc = doc['nodes']
    if not isinstance(nodes_doc, dict):
        raise fail("'nodes' must be a mapping {id: [x, y]}")
    nodes = {str(k): _point(v, f'nodes.{k}', fail) for k, v in nodes_doc.items()}
    if len(nodes) != len(nodes_doc):
        raise fail('nodes: two node ids are the same once written as text')
    edges_doc = doc['edges']
    if not isinstance(edges_doc, list):
        raise fail("'edges' must be a list of [a, b]")
    edges = []
    for index, item in enumerate(edges_doc):
        if not (isinstance(item, list) and len(item) == 2):
            raise fail(f'edges[{index}] = {item!r} must be [a, b]')
        edges.append((str(item[0]), str(item[1])))
    width = doc['tunnel_width_m']
    if isinstance(width, bool) or not isinstance(width, (int, float)):
        raise fail(f'tunnel_width_m = {width!r} must be a number')
    return TunnelWorld(
        name=str(doc.get('name', pathlib.Path(source).stem)),
        base=_point(doc['base'], 'base', fail), tunnel_width_m=float(width), nodes=nodes,
        edges=edges, start=str(doc['start']), frontier_step_m=frontier_step_m,
        nlos_penalty_db=nlos_penalty_db, channel=channel, source=source)


def _point(value: Any, name: str, fail: Any) -> Point:
    ok = (isinstance(value, list) and len(value) == 2
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
          and all(math.isfinite(v) for v in value))
    if not ok:
        raise fail(f'{name} = {value!r} must be [x, y] (finite numbers)')
    return (float(value[0]), float(value[1]))
