"""World state to ROS messages: poses, RViz markers and diagnostics."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point as PointMsg, PoseStamped
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from achord_comms_model.comms_class import CommsClass
from achord_sim.airtime import AirtimeCounters
from achord_sim.motion import Mode, MotionState
from achord_sim.world import Point
from achord_sim.world_state import LinkState, WorldState

FRAME = 'map'
_GREEN = ColorRGBA(r=0.1, g=0.8, b=0.2, a=1.0)
_YELLOW = ColorRGBA(r=0.95, g=0.8, b=0.1, a=1.0)
_RED = ColorRGBA(r=0.9, g=0.1, b=0.1, a=0.6)
# Robot colours by mode: apart from the link colours, so a returning robot stands out.
_MODE_COLOURS = {
    Mode.SCRIPTED: ColorRGBA(r=1.0, g=0.5, b=0.0, a=1.0),   # orange
    Mode.EXPLORING: ColorRGBA(r=0.1, g=0.7, b=1.0, a=1.0),  # sky blue
    Mode.RETURNING: ColorRGBA(r=1.0, g=0.1, b=0.8, a=1.0),  # magenta
    Mode.WAITING: ColorRGBA(r=0.6, g=0.6, b=0.6, a=1.0),    # grey
}


def pose(position: Point, stamp: Time) -> PoseStamped:
    """Return a robot's pose in the map frame (facing +x; the world has no headings)."""
    msg = PoseStamped()
    msg.header.frame_id = FRAME
    msg.header.stamp = stamp
    msg.pose.position.x, msg.pose.position.y = position
    msg.pose.orientation.w = 1.0
    return msg


def link_colour(link: LinkState) -> ColorRGBA:
    """Return green for strong comms, yellow for weak, red for none."""
    return {CommsClass.STRONG: _GREEN, CommsClass.WEAK: _YELLOW}.get(link.comms, _RED)


def mode_colour(mode: Mode) -> ColorRGBA:
    """Return orange for scripted, blue for exploring, magenta for returning, grey waiting."""
    return _MODE_COLOURS[mode]


def markers(world: WorldState, base: Point, robots: list[str], stamp: Time) -> MarkerArray:
    """Return base, robots (coloured and labelled by mode) and links, with stable ids."""
    out = MarkerArray()
    base_marker = _marker('base', 0, Marker.CUBE, stamp, size=1.5)
    base_marker.pose.position.x, base_marker.pose.position.y = base
    base_marker.color = ColorRGBA(r=0.2, g=0.4, b=1.0, a=1.0)
    out.markers.append(base_marker)
    for index, robot in enumerate(robots):
        dot = _marker('robots', index, Marker.SPHERE, stamp, size=1.0)
        dot.pose.position.x, dot.pose.position.y = world.positions[robot]
        motion = world.motions.get(robot)
        mode = motion.mode if motion is not None else Mode.SCRIPTED
        dot.color = mode_colour(mode)
        dot.text = robot
        out.markers.append(dot)
        label = _marker('labels', index, Marker.TEXT_VIEW_FACING, stamp, size=1.0)
        label.pose.position.x, label.pose.position.y = world.positions[robot]
        label.pose.position.z = 1.5
        label.color = dot.color
        label.text = f'{robot} {mode.value}'
        out.markers.append(label)
        line = _marker('links', index, Marker.LINE_LIST, stamp, size=0.2)
        line.pose.orientation.w = 1.0
        line.points = [PointMsg(x=base[0], y=base[1]),
                       PointMsg(x=world.positions[robot][0], y=world.positions[robot][1])]
        line.color = link_colour(world.links[robot])
        out.markers.append(line)
    return out


def _marker(ns: str, index: int, kind: int, stamp: Time, *, size: float) -> Marker:
    marker = Marker()
    marker.header.frame_id = FRAME
    marker.header.stamp = stamp
    marker.ns, marker.id, marker.type, marker.action = ns, index, kind, Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = size
    return marker


def link_diagnostic(name: str, link: LinkState,
                    counters: dict[str, AirtimeCounters]) -> DiagnosticStatus:
    """Return one link's health: its quality now and what it did to datagrams so far."""
    status = DiagnosticStatus(name=f'achord_sim: link {name}', hardware_id=name)
    status.level = DiagnosticStatus.OK if link.up else DiagnosticStatus.WARN
    status.message = f'SNR {link.snr_db:.1f} dB' if link.up else 'no comms'
    values = {'distance_m': f'{link.distance_m:.1f}', 'snr_db': f'{link.snr_db:.2f}',
              'loss': f'{link.loss:.3f}', 'rate_bytes_per_s': f'{link.rate_bytes_per_s:.0f}'}
    for direction, c in counters.items():
        for field in ('delivered', 'lost', 'queue_drops', 'link_down_drops'):
            values[f'{direction}.{field}'] = str(getattr(c, field))
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status


def robot_diagnostic(robot: str, motion: MotionState, base_distance_m: float) -> DiagnosticStatus:
    """Return one robot's motion: who drives it (its mode), which way and how far out."""
    status = DiagnosticStatus(name=f'achord_sim: robot {robot}', hardware_id=robot)
    status.level = DiagnosticStatus.OK if not motion.unknown_states else DiagnosticStatus.WARN
    status.message = f'{motion.mode.value}, {motion.heading.value}'
    if motion.unknown_states:
        status.message += f', {motion.unknown_states} unknown behavior/state ignored'
    values = {'mode': motion.mode.value, 'leg': motion.leg.value,
              'heading': motion.heading.value, 'progress_m': f'{motion.progress_m:.1f}',
              'distance_to_base_m': f'{base_distance_m:.1f}',
              'x': f'{motion.position[0]:.2f}', 'y': f'{motion.position[1]:.2f}',
              'states_received': str(motion.states_received),
              'unknown_states': str(motion.unknown_states)}
    status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
    return status
