"""Conversions between ROS messages and the comms model's core types (the only place for them)."""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Iterable, Mapping

from achord_msgs.msg import (BottleneckSnr, BottleneckSnrArray, DropIntent,
                             IrmDelta as IrmDeltaMsg, IrmEdge as IrmEdgeMsg,
                             IrmNode as IrmNodeMsg, LinkStatus, LocalTopology,
                             MeshNodeState)
from builtin_interfaces.msg import Duration as DurationMsg, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
from numpy.typing import NDArray
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from achord_comms_model.comms_class import CommsClass, CommsThresholds
from achord_comms_model.connectivity_map import GridSpec
from achord_comms_model.errors import CommsModelError, MissingOriginError
from achord_comms_model.geometry import as_position
from achord_comms_model.irm import Irm, IrmDelta, IrmEdge, IrmNode, IrmNodeType
from achord_comms_model.irm_recorder import DropClaim, DropKind
from achord_comms_model.mesh import MeshNodeKind, Route
from achord_comms_model.propagation import spectral_efficiency

NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1


# ----------------------------------------------------------------- time
def time_to_ns(stamp: Time) -> int:
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_time(ns: int) -> Time:
    """Return integer nanoseconds as builtin_interfaces/Time (int32 seconds: up to 2038)."""
    sec = ns // NS_PER_S
    if not 0 <= sec <= _INT32_MAX:
        raise CommsModelError(f'stamp {ns} ns does not fit builtin_interfaces/Time')
    return Time(sec=sec, nanosec=ns % NS_PER_S)


def _point(position: Iterable[float]) -> Point:
    x, y, z = position
    return Point(x=float(x), y=float(y), z=float(z))


def _position(point: Point, what: str) -> tuple[float, float, float]:
    return as_position((point.x, point.y, point.z), what=what)


# ----------------------------------------------------------------- mesh
@dataclass(frozen=True)
class MeshNodeUpdate:
    """A MeshNodeState, checked."""

    id: str
    kind: MeshNodeKind
    position: tuple[float, float, float]
    tx_power_dbm: float
    noise_dbm: float
    removed: bool


def mesh_node_from_msg(msg: MeshNodeState) -> MeshNodeUpdate:
    """Check a MeshNodeState; raises CommsModelError subclasses on bad input."""
    if not msg.id:
        raise CommsModelError('MeshNodeState with an empty id')
    kind = MeshNodeKind.parse(msg.kind)
    position = (0.0, 0.0, 0.0) if msg.removed else _position(msg.position, f"'{msg.id}'")
    return MeshNodeUpdate(msg.id, kind, position, msg.tx_power_dbm, msg.noise_dbm, msg.removed)


def route_to_msg(route: Route, thresholds: CommsThresholds) -> BottleneckSnr:
    """Return one route as BottleneckSnr."""
    snr = route.snr_db
    return BottleneckSnr(
        node_id=route.node_id, snr_db=snr,
        comms_class=int(thresholds.classify(snr)),
        spectral_efficiency_bps_per_hz=float(spectral_efficiency(snr))
        if math.isfinite(snr) else (math.inf if snr > 0 else 0.0),
        route=list(route.path), link_snr_db=list(route.link_snr_db),
        link_measured=list(route.link_measured))


def routes_to_msg(routes: Mapping[str, Route], thresholds: CommsThresholds, stamp: Time,
                  frame_id: str) -> BottleneckSnrArray:
    """Return every robot's route in one message."""
    msg = BottleneckSnrArray()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.robots = [route_to_msg(routes[k], thresholds) for k in sorted(routes)]
    return msg


def occupancy_grid(grid: GridSpec, cells: NDArray[np.int8], *, frame_id: str,
                   stamp: Time) -> OccupancyGrid:
    """Return the connectivity map as OccupancyGrid (row-major, row 0 at origin y)."""
    msg = OccupancyGrid()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.info.map_load_time = stamp
    msg.info.resolution = float(grid.resolution_m)
    msg.info.width = grid.width
    msg.info.height = grid.height
    msg.info.origin.position = Point(x=grid.origin_x_m, y=grid.origin_y_m, z=grid.z_m)
    msg.info.origin.orientation.w = 1.0
    msg.data = np.ascontiguousarray(cells, dtype=np.int8).ravel().tobytes()
    return msg


# ----------------------------------------------------------------- recorder inputs
def _check_frame(frame_id: str, expected: str, what: str) -> None:
    if frame_id and frame_id != expected:
        raise CommsModelError(f"{what} in frame '{frame_id}', expected '{expected}'")


def pose_position(msg: PoseStamped, frame_id: str) -> tuple[float, float, float]:
    """Return a pose's position; raise on another frame or a non-finite position."""
    _check_frame(msg.header.frame_id, frame_id, 'pose')
    return _position(msg.pose.position, 'pose')


def bottleneck_by_robot(msg: BottleneckSnrArray) -> dict[str, float]:
    """Return each member's bottleneck SNR by mesh id (-inf: no route)."""
    return {entry.node_id: float(entry.snr_db) for entry in msg.robots}


def peer_heard_age_s(msg: LinkStatus, peer: str) -> float | None:
    """Return how long ago a bridge heard `peer` (inf: unreachable; None: not its peer)."""
    for link in msg.peers:
        if link.peer == peer:
            age = float(link.last_heard_age_s)
            return age if link.connected and age >= 0 else math.inf
    return None


def topology_from_msg(msg: LocalTopology, frame_id: str
                      ) -> tuple[list[tuple[float, float, float]], bool]:
    """Return (openings, at_junction); openings unchecked, the recorder counts bad ones."""
    _check_frame(msg.header.frame_id, frame_id, 'local topology')
    return [(p.x, p.y, p.z) for p in msg.openings], bool(msg.at_junction)


def drop_claim_from_msg(msg: DropIntent, frame_id: str) -> DropClaim:
    """Check a DropIntent; raises CommsModelError subclasses on bad input."""
    _check_frame(msg.header.frame_id, frame_id, 'drop claim')
    if not msg.robot:
        raise CommsModelError('drop claim with an empty robot id')
    try:
        kind = DropKind(int(msg.kind))
    except ValueError:
        raise CommsModelError(f'drop claim of unknown kind {msg.kind}') from None
    return DropClaim(msg.robot, kind, _position(msg.position, 'drop claim'), int(msg.slot))


def radio_mesh_state(radio_id: str, position: Iterable[float] | None, *, frame_id: str,
                     stamp: Time) -> MeshNodeState:
    """Return the mesh/nodes message of a radio (position None: removed)."""
    msg = MeshNodeState(id=radio_id, kind=MeshNodeState.KIND_RADIO, tx_power_dbm=math.nan,
                        noise_dbm=math.nan, removed=position is None)
    if position is not None:
        msg.position = _point(position)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


# ----------------------------------------------------------------- IRM records
def irm_node_to_msg(node: IrmNode, thresholds: CommsThresholds) -> IrmNodeMsg:
    """Return an IRM node record as a message."""
    comms = CommsClass.STRONG if node.type is IrmNodeType.BASE else thresholds.classify(
        node.snr_db)
    return IrmNodeMsg(id=node.id, type=int(node.type), position=_point(node.position),
                      snr_db=node.snr_db, comms_class=int(comms), label=node.label,
                      origin=node.origin, stamp=ns_to_time(node.stamp_ns), deleted=node.deleted)


def irm_node_from_msg(msg: IrmNodeMsg) -> IrmNode:
    """Return the record of a message; raises UnknownNodeTypeError / InvalidPositionError / ..."""
    node_type = IrmNodeType.parse(msg.type)
    position = _position(msg.position, f"IRM node '{msg.id}'")
    _require_origin(msg.origin)
    return IrmNode(msg.id, node_type, position, time_to_ns(msg.stamp), msg.origin,
                   float(msg.snr_db), msg.label, bool(msg.deleted))


def irm_edge_to_msg(edge: IrmEdge) -> IrmEdgeMsg:
    """Return an IRM edge record as a message."""
    return IrmEdgeMsg(a=edge.a, b=edge.b, cost_m=edge.cost_m, traversable=edge.traversable,
                      origin=edge.origin, stamp=ns_to_time(edge.stamp_ns), deleted=edge.deleted)


def irm_edge_from_msg(msg: IrmEdgeMsg) -> IrmEdge:
    """Return the record of a message; raises InvalidDistanceError / MissingOriginError / ..."""
    edge = IrmEdge(msg.a, msg.b, float(msg.cost_m), time_to_ns(msg.stamp), msg.origin,
                   bool(msg.traversable), bool(msg.deleted))
    _require_origin(msg.origin)
    return edge


def _require_origin(origin: str) -> None:
    if not origin:
        # It orders last-writer-wins; a record without one is malformed (IrmNode.msg).
        raise MissingOriginError('no origin (robot id of the writer)')


@dataclass
class DeltaConversion:
    """Records of a received delta that could be read, and why the others could not."""

    delta: IrmDelta
    rejections: list[str] = field(default_factory=list)


def delta_from_msg(msg: IrmDeltaMsg) -> DeltaConversion:
    """Read a delta message record by record; a bad record is rejected, not the whole delta."""
    rejections: list[str] = []
    nodes, edges = [], []
    for node_msg in msg.nodes:
        try:
            nodes.append(irm_node_from_msg(node_msg))
        except CommsModelError as error:
            rejections.append(f"{type(error).__name__}: node '{node_msg.id}': {error}")
    for edge_msg in msg.edges:
        try:
            edges.append(irm_edge_from_msg(edge_msg))
        except CommsModelError as error:
            rejections.append(
                f"{type(error).__name__}: edge '{edge_msg.a}'-'{edge_msg.b}': {error}")
    return DeltaConversion(IrmDelta(msg.origin, int(msg.from_version), int(msg.to_version),
                                    tuple(nodes), tuple(edges)), rejections)


def delta_to_msg(delta: IrmDelta, thresholds: CommsThresholds, stamp: Time,
                 frame_id: str) -> IrmDeltaMsg:
    """Return a delta as a message."""
    msg = IrmDeltaMsg(origin=delta.origin, from_version=delta.from_version,
                      to_version=delta.to_version,
                      nodes=[irm_node_to_msg(n, thresholds) for n in delta.nodes],
                      edges=[irm_edge_to_msg(e) for e in delta.edges])
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    return msg


# ----------------------------------------------------------------- markers
_TYPE_STYLE = {
    IrmNodeType.FRONTIER: (Marker.SPHERE, 0.8, (0.2, 0.5, 1.0)),
    IrmNodeType.BREADCRUMB: (Marker.SPHERE, 0.4, (0.85, 0.85, 0.85)),
    IrmNodeType.COMMS_CHECKPOINT: (Marker.SPHERE, 1.0, (1.0, 1.0, 1.0)),
    IrmNodeType.DROPPED_RADIO: (Marker.CUBE, 0.8, (0.9, 0.2, 0.9)),
    IrmNodeType.RADIO_DEPLOYMENT_INTENT: (Marker.CYLINDER, 0.8, (0.6, 0.3, 0.9)),
    IrmNodeType.BASE: (Marker.CUBE, 2.0, (1.0, 0.1, 0.1)),
}
_CLASS_RGB = {CommsClass.STRONG: (0.16, 0.67, 0.24), CommsClass.WEAK: (0.94, 0.7, 0.12),
              CommsClass.NONE: (0.3, 0.3, 0.33)}
EDGE_NAMESPACE = 'irm/edges'
BLOCKED_EDGE_NAMESPACE = 'irm/blocked_edges'


def marker_namespace(node_type: IrmNodeType) -> str:
    """Return the stable marker namespace of a node type, e.g. 'irm/comms_checkpoint'."""
    return f'irm/{node_type.name.lower()}'


class MarkerIds:
    """Stable marker ids: each IRM node id keeps its number for the life of the process."""

    def __init__(self) -> None:
        self._ids: dict[str, int] = {}
        self._shown: dict[str, str] = {}

    def id_of(self, node_id: str) -> int:
        """Return the marker id of an IRM node (assigned on first use)."""
        return self._ids.setdefault(node_id, len(self._ids))

    def markers(self, irm: Irm, *, frame_id: str, stamp: Time) -> MarkerArray:
        """Return markers for every live node and the edges; DELETE for nodes gone since."""
        array = MarkerArray()
        shown: dict[str, str] = {}
        for node in irm.nodes():
            kind, size, rgb = _TYPE_STYLE[node.type]
            if node.type is IrmNodeType.COMMS_CHECKPOINT:
                rgb = _CLASS_RGB[irm.comms_class(node)]
            ns = marker_namespace(node.type)
            marker = _marker(ns, self.id_of(node.id), kind, frame_id, stamp)
            marker.pose.position = _point(node.position)
            marker.pose.orientation.w = 1.0
            marker.scale.x = marker.scale.y = marker.scale.z = size
            marker.color = ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=0.9)
            array.markers.append(marker)
            shown[node.id] = ns
        for node_id, ns in self._shown.items():
            if shown.get(node_id) != ns:
                gone = _marker(ns, self.id_of(node_id), Marker.SPHERE, frame_id, stamp)
                gone.action = Marker.DELETE
                array.markers.append(gone)
        self._shown = shown
        for ns, traversable, rgb in ((EDGE_NAMESPACE, True, (0.6, 0.6, 0.6)),
                                     (BLOCKED_EDGE_NAMESPACE, False, (0.9, 0.1, 0.1))):
            lines = _marker(ns, 0, Marker.LINE_LIST, frame_id, stamp)
            lines.pose.orientation.w = 1.0
            lines.scale.x = 0.15
            lines.color = ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=0.8)
            for edge in irm.edges():
                if edge.traversable is traversable and edge.a in shown and edge.b in shown:
                    lines.points.append(_point(irm.node(edge.a).position))
                    lines.points.append(_point(irm.node(edge.b).position))
            array.markers.append(lines)
        return array


def _marker(ns: str, marker_id: int, kind: int, frame_id: str, stamp: Time) -> Marker:
    marker = Marker(ns=ns, id=marker_id, type=kind, action=Marker.ADD)
    marker.header.frame_id = frame_id
    marker.header.stamp = stamp
    marker.lifetime = DurationMsg(sec=0, nanosec=0)
    return marker


# ----------------------------------------------------------------- diagnostics
def diagnostics(name: str, hardware_id: str, level: bytes, message: str,
                values: Mapping[str, object], stamp: Time) -> DiagnosticArray:
    """Return a one-status DiagnosticArray with every value as text (level: DiagnosticStatus.*)."""
    status = DiagnosticStatus(level=level, name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
