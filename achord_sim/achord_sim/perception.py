"""
What a robot's perception reports about the tunnel around it (LocalTopology), from the world.

On a robot this comes from the SLAM map's topological layer; here it comes from the tunnel
network. An opening is where the robot's view along a tunnel ends: the farthest perception
waypoint within sensing range and in line of sight, each way along the tunnel it is on, or
along every tunnel that meets at the node it stands at. The IRM server turns openings into
frontiers and tombstones them once a robot has been there; since the view reaches past the
waypoint a robot is driving to (sensing range > step + visit radius), the next frontier is in
the IRM before the current one is visited and exploration never runs dry mid-tunnel. No rclpy.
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
    directions: list[list[Point]] = []
    if node is not None:
        for _, _, data in world.graph.edges(node, data=True):
            index = data['index']
            edge = world.edges[index]
            count = len(edge.stations_m)
            order = range(1, count) if edge.a == node else range(count - 2, -1, -1)
            directions.append([world.waypoint(index, station) for station in order])
        branches = world.degree(node)
    else:
        place = world.project(position)
        stations = world.edges[place.edge].stations_m
        ahead = [s for s in stations if s > place.along_m + _ON_WAYPOINT_M]
        behind = [s for s in stations if s < place.along_m - _ON_WAYPOINT_M]
        directions = [[world.point_on(place.edge, s) for s in ahead],
                      [world.point_on(place.edge, s) for s in reversed(behind)]]
        branches = 2
    openings = []
    for points in directions:
        seen = None
        for p in points:  # nearest first: the view ends at the first one out of range or sight
            if math.dist(p, position) > sensing_range_m or not world.line_of_sight(position, p):
                break
            seen = p
        if seen is not None:
            openings.append(seen)
    return TopologyView(tuple(openings), branches, node)


def _node_near(world: TunnelWorld, position: Point, radius_m: float) -> str | None:
    best, best_d = None, radius_m
    for name, p in world.nodes.items():
        d = math.dist(p, position)
        if d <= best_d:
            best, best_d = name, d
    return best
