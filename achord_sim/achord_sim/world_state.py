"""
The state of the simulated world at one instant: where everyone is and what the mesh offers.

Members of the mesh are the base, the robots and the dropped radios; each pair's link follows
from the tunnel world's SNR model, and each robot's route to the base is the one the mesh
snapshot forwards along (so the markers and diagnostics show what the channel really does).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Mapping

from achord_comms_model.comms_class import CommsClass, CommsThresholds
from achord_sim.mesh_channel import MeshSnapshot
from achord_sim.motion import MotionState
from achord_sim.tunnel_world import Point

NO_BEHAVIOR = 'NO_BEHAVIOR'


@dataclass(frozen=True)
class MeshLink:
    """One usable link (SNR > 0 dB) between two mesh members."""

    a: str
    b: str
    snr_db: float
    comms: CommsClass


@dataclass(frozen=True)
class RouteToBase:
    """How one robot reaches the base right now."""

    robot: str
    # Members a datagram visits, the robot first and the base last; () when unreachable.
    route: tuple[str, ...]
    bottleneck_snr_db: float
    comms: CommsClass
    distance_m: float

    @property
    def hops(self) -> int:
        """Count the radio hops of the route (0 when unreachable)."""
        return max(0, len(self.route) - 1)

    @property
    def up(self) -> bool:
        """Return whether the robot has any route to the base."""
        return bool(self.route)


@dataclass(frozen=True)
class WorldState:
    """Positions, motions, radios and the mesh at time t_s."""

    t_s: float
    base_id: str
    base: Point
    positions: Mapping[str, Point]
    radios: Mapping[str, Point]
    links: tuple[MeshLink, ...]
    to_base: Mapping[str, RouteToBase]
    motions: Mapping[str, MotionState] = field(default_factory=dict)
    # Latest behaviour state name per robot (NO_BEHAVIOR before the first one).
    behaviors: Mapping[str, str] = field(default_factory=dict)


def mesh_members(base_id: str, base: Point, positions: Mapping[str, Point],
                 radios: Mapping[str, Point]) -> dict[str, Point]:
    """Return every mesh member's position: base, robots and dropped radios."""
    members = {base_id: base}
    members.update(positions)
    members.update(radios)
    return members


def world_with(t_s: float, motions: Mapping[str, MotionState], *, base_id: str, base: Point,
               radios: Mapping[str, Point], snapshot: MeshSnapshot,
               behaviors: Mapping[str, str] | None = None,
               thresholds: CommsThresholds = CommsThresholds()) -> WorldState:
    """Return the world at t_s, with the links and routes of the given mesh snapshot."""
    positions = {robot: motion.position for robot, motion in motions.items()}
    names = sorted(snapshot.members)
    links = []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            snr = snapshot.link_snr_db(a, b)
            if snr > 0.0:
                links.append(MeshLink(a, b, snr, thresholds.classify(snr)))
    to_base = {}
    for robot, position in positions.items():
        route = snapshot.route(robot, base_id)
        snr = snapshot.bottleneck_snr_db(robot, base_id) if route else -math.inf
        comms = thresholds.classify(snr) if route else CommsClass.NONE
        to_base[robot] = RouteToBase(robot, route, snr, comms, math.dist(position, base))
    return WorldState(t_s, base_id, base, positions, dict(radios), tuple(links), to_base,
                      dict(motions),
                      {r: (behaviors or {}).get(r, NO_BEHAVIOR) for r in positions})
