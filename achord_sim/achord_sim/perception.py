"""
What a robot's perception reports about the tunnel around it (LocalTopology), from the world.

On a robot this comes from the SLAM map's topological layer; here it comes from the tunnel
network. Openings are the perception waypoints next to the robot: on a plain stretch the next
one each way along its tunnel, at a node the first one along every tunnel that meets there;
only those within sensing range and in line of sight count. The IRM server turns openings
into frontiers and tombstones them once a robot has been there, so every waypoint on the way
is a frontier in turn and exploration proceeds step by step. No rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from achord_sim.tunnel_world import Point, TunnelWorld

DEFAULT_SENSING_RANGE_M = 15.0
VERTEX_RADIUS_M = 2.0
_ON_WAYPOINT_M = 1e-3


@dataclass(frozen=True)
class TopologyView:
    """One robot's view: openings in sight, and how many tunnels meet where it stands."""

    openings: tuple[Point, ...]
    branches: int
    # The network node the robot stands at (within VERTEX_RADIUS_M), None between nodes.
    node: str | None

    @property
    def at_junction(self) -> bool:
        """Return whether three or more tunnels meet where the robot stands."""
        return self.branches >= 3


def perceive(world: TunnelWorld, position: Point, *,
             sensing_range_m: float = DEFAULT_SENSING_RANGE_M,
             vertex_radius_m: float = VERTEX_RADIUS_M) -> TopologyView:
    """Return what a robot at position sees."""
    node = _node_near(world, position, vertex_radius_m)
    if node is not None:
        candidates = []
        for _, _, data in world.graph.edges(node, data=True):
            index = data['index']
            edge = world.edges[index]
            station = 1 if edge.a == node else len(edge.stations_m) - 2
            candidates.append(world.waypoint(index, station))
        branches = world.degree(node)
    else:
        place = world.project(position)
        stations = world.edges[place.edge].stations_m
        ahead = [s for s in stations if s > place.along_m + _ON_WAYPOINT_M]
        behind = [s for s in stations if s < place.along_m - _ON_WAYPOINT_M]
        candidates = [world.point_on(place.edge, s) for s in (ahead[:1] + behind[-1:])]
        branches = 2
    openings = tuple(p for p in candidates
                     if math.dist(p, position) <= sensing_range_m
                     and world.line_of_sight(position, p))
    return TopologyView(openings, branches, node)


def _node_near(world: TunnelWorld, position: Point, radius_m: float) -> str | None:
    best, best_d = None, radius_m
    for name, p in world.nodes.items():
        d = math.dist(p, position)
        if d <= best_d:
            best, best_d = name, d
    return best
