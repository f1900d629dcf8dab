"""World state to ROS messages: poses, perception, RViz markers and diagnostics."""

from __future__ import annotations

from typing import Any, Mapping

from achord_comms_model.comms_class import CommsClass
from achord_msgs.msg import LocalTopology
from achord_sim.motion import MotionState
from achord_sim.perception import TopologyView
from achord_sim.tunnel_world import Point, TunnelWorld
from achord_sim.world_state import NO_BEHAVIOR, RouteToBase, WorldState
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point as PointMsg, PoseStamped
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

FRAME = 'map'
_GREEN = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0)
_YELLOW = ColorRGBA(r=0.95, g=0.8, b=0.1, a=1.0)
_RED = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.6)
_TUNNEL = ColorRGBA(r=0.45, g=0.35, b=0.25, a=0.8)
_RADIO = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
# Robot colours by behaviour state: apart from the link colours, so a returning robot stands out.
_BEHAVIOR_COLOURS = {
    NO_BEHAVIOR: ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0),  # orange
    'EXPLORING': ColorRGBA(r=0.1, g=0.7, b=1.0, a=1.0),  # sky blue
    'RETURNING': ColorRGBA(r=1.0, g=0.1, b=0.8, a=1.0),  # magenta
    'WAITING': ColorRGBA(r=0.6, g=0.6, b=0.6, a=1.0),    # grey
}


def pose(position: Point, stamp: Time) -> PoseStamped:
    """Return a robot's pose in the map frame (facing +x; the world has no headings)."""
    msg = PoseStamped()
    msg.header.frame_id = FRAME
    msg.header.stamp = stamp
    msg.pose.position.x, msg.pose.position.y = position
    msg.pose.orientation.w = 1.0
    return msg


def topology(robot: str, view: TopologyView, stamp: Time) -> LocalTopology:
    """Return a robot's perception view as LocalTopology."""
    msg = LocalTopology(robot=robot, at_junction=view.at_junction,
                        branches=max(0, min(255, view.branches)))
    msg.header.frame_id = FRAME
    msg.header.stamp = stamp
    msg.openings = [PointMsg(x=p[0], y=p[1]) for p in view.openings]
    return msg


def comms_colour(comms: CommsClass) -> ColorRGBA:
    """Return green for strong comms, yellow for weak, red for none."""
    return {CommsClass.STRONG: _GREEN, CommsClass.WEAK: _YELLOW}.get(comms, _RED)


def behavior_colour(state: str) -> ColorRGBA:
    """Return blue exploring, magenta returning, grey waiting, orange without a behaviour."""
    return _BEHAVIOR_COLOURS.get(state, _BEHAVIOR_COLOURS[NO_BEHAVIOR])


def tunnel_markers(world: TunnelWorld, stamp: Time) -> list[Marker]:
    """Return the tunnels as one line list (drawn at the tunnel width)."""
    line = _marker('tunnels', 0, Marker.LINE_LIST, stamp, size=world.tunnel_width_m)
    line.color = _TUNNEL
    for edge in world.edges:
        for name in (edge.a, edge.b):
            x, y = world.nodes[name]
            line.points.append(PointMsg(x=x, y=y, z=-0.5))
    return [line]


def markers(world: WorldState, robots: list[str], stamp: Time,
            tunnels: TunnelWorld | None = None) -> MarkerArray:
    """Return tunnels, base, robots (by behaviour), radios and mesh links, with stable ids."""
    out = MarkerArray()
    if tunnels is not None:
        out.markers.extend(tunnel_markers(tunnels, stamp))
    base_marker = _marker('base', 0, Marker.CUBE, stamp, size=1.5)
    base_marker.pose.position.x, base_marker.pose.position.y = world.base
    base_marker.color = ColorRGBA(r=0.2, g=0.4, b=1.0, a=1.0)
    out.markers.append(base_marker)
    for index, robot in enumerate(robots):
        state = world.behaviors.get(robot, NO_BEHAVIOR)
        dot = _marker('robots', index, Marker.SPHERE, stamp, size=1.0)
        dot.pose.position.x, dot.pose.position.y = world.positions[robot]
        dot.color = behavior_colour(state)
        dot.text = robot
        out.markers.append(dot)
        label = _marker('labels', index, Marker.TEXT_VIEW_FACING, stamp, size=1.0)
        label.pose.position.x, label.pose.position.y = world.positions[robot]
        label.pose.position.z = 1.5
        label.color = dot.color
        route = world.to_base.get(robot)
        hops = f' {route.hops} hop(s)' if route is not None and route.up else ' no route'
        label.text = f'{robot} {state}{hops}'
        out.markers.append(label)
    radios = _marker('radios', 0, Marker.CUBE_LIST, stamp, size=0.6)
    radios.color = _RADIO
    radios.points = [PointMsg(x=p[0], y=p[1], z=0.3) for p in world.radios.values()]
    out.markers.append(radios)
    links = _marker('links', 0, Marker.LINE_LIST, stamp, size=0.2)
    positions = dict(world.radios)
    positions.update(world.positions)
    positions[world.base_id] = world.base
    for link in world.links:
        for name in (link.a, link.b):
            x, y = positions[name]
            links.points.append(PointMsg(x=x, y=y, z=0.5))
            links.colors.append(comms_colour(link.comms))
    out.markers.append(links)
    return out


def _marker(ns: str, index: int, kind: int, stamp: Time, *, size: float) -> Marker:
    marker = Marker()
    marker.header.frame_id = FRAME
    marker.header.stamp = stamp
    marker.ns, marker.id, marker.type, marker.action = ns, index, kind, Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = size
    marker.color.a = 1.0
    return marker


def route_diagnostic(base_id: str, route: RouteToBase) -> DiagnosticStatus:
    """Return one robot's route to the base: hops, bottleneck SNR and who relays."""
    name = f'{route.robot}-{base_id}'
    status = DiagnosticStatus(name=f'achord_sim: route {name}', hardware_id=route.robot)
    status.level = DiagnosticStatus.OK if route.up else DiagnosticStatus.WARN
    status.message = (f'{route.hops} hop(s), bottleneck {route.bottleneck_snr_db:.1f} dB'
                      if route.up else 'no route to the base')
    values = {'route': ' > '.join(route.route), 'hops': str(route.hops),
              'bottleneck_snr_db': f'{route.bottleneck_snr_db:.2f}',
              'comms': route.comms.name.lower(), 'distance_m': f'{route.distance_m:.1f}'}
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status


def robot_diagnostic(robot: str, motion: MotionState, behavior: str,
                     base_distance_m: float) -> DiagnosticStatus:
    """Return one robot's motion: where it is, where it goes, what its behaviour says."""
    status = DiagnosticStatus(name=f'achord_sim: robot {robot}', hardware_id=robot)
    status.level = DiagnosticStatus.OK
    goal = motion.goal
    status.message = (f'{behavior}, ' + ('driving' if motion.moving else 'stopped')
                      + ('' if goal is not None else ', no goal yet'))
    values = {'behavior': behavior, 'moving': str(motion.moving).lower(),
              'x': f'{motion.position[0]:.2f}', 'y': f'{motion.position[1]:.2f}',
              'goal': '' if goal is None else f'{goal[0]:.2f},{goal[1]:.2f}',
              'remaining_m': f'{motion.remaining_m:.1f}',
              'travelled_m': f'{motion.travelled_m:.1f}',
              'distance_to_base_m': f'{base_distance_m:.1f}',
              'goals_received': str(motion.goals_received)}
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status


def mesh_diagnostic(world: WorldState, relay_stats: Mapping[str, Any],
                    counters: Mapping[str, int]) -> DiagnosticStatus:
    """Return the mesh as a whole: members, links, and the relay's and world's counters."""
    status = DiagnosticStatus(name='achord_sim: mesh', hardware_id='mesh')
    status.level = DiagnosticStatus.OK
    status.message = (f'{len(world.radios)} radio(s), {len(world.links)} link(s), '
                      f'{sum(r.up for r in world.to_base.values())}/{len(world.to_base)} '
                      'robots reach the base')
    values = {'radios': str(len(world.radios)), 'links': str(len(world.links))}
    values.update({k: str(v) for k, v in counters.items()})
    for key, value in _flat(relay_stats, 'relay'):
        values[key] = value
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status


def _flat(value: Any, prefix: str, depth: int = 0) -> list[tuple[str, str]]:
    """Flatten the relay's stats to key/value pairs (numbers and strings only, bounded)."""
    if isinstance(value, Mapping) and depth < 3:
        out = []
        for key, item in value.items():
            out.extend(_flat(item, f'{prefix}.{key}', depth + 1))
        return out
    if isinstance(value, (int, float, str, bool)):
        return [(prefix, str(value))]
    return []
