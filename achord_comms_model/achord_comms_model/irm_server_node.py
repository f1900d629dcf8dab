"""
irm_server node: one robot's (or the base's) Information RoadMap behind services and topics.

Topics and services (relative, so `-r __ns:=/spot1` applies):
  srv  irm/update               achord_msgs/IrmUpdate             add/update/delete records
  srv  irm/get_graph            achord_msgs/IrmGetGraph           whole graph or delta since
  srv  irm/nearest_checkpoint   achord_msgs/IrmNearestCheckpoint  nearest strong (closer to base)
  pub  irm/delta                achord_msgs/IrmDelta (key QoS)    changes, for the Data Reporter
  sub  irm/delta_in             achord_msgs/IrmDelta (key QoS)    deltas from other robots
  sub  mesh/nodes               achord_msgs/MeshNodeState         radios -> IRM nodes, refresh
  pub  mesh/nodes               achord_msgs/MeshNodeState (key)   teammates' radios from the IRM
  sub  pose                     geometry_msgs/PoseStamped         recorder (recorder.enabled)
  sub  comms/bottleneck_snr     achord_msgs/BottleneckSnrArray    recorder: this robot's SNR
  sub  perception/topology      achord_msgs/LocalTopology         recorder: frontiers, junctions
  sub  ncds/drop_claims         achord_msgs/DropIntent            recorder: intents, radios
  cli  comms/predict_snr        achord_msgs/PredictSnr            checkpoint SNR refresh (async)
  pub  irm/markers              visualization_msgs/MarkerArray    stable namespaces and ids
  pub  /diagnostics             diagnostic_msgs/DiagnosticArray
"""

from __future__ import annotations

import math

from achord_common import qos
from achord_common.counters import Counters, LogOnce
from achord_common.entrypoint import run_node
from achord_common.params import declare_all
from achord_msgs.msg import (BottleneckSnrArray, DropIntent, IrmDelta as IrmDeltaMsg,
                             LinkStatus, LocalTopology, MeshNodeState)
from achord_msgs.srv import IrmGetGraph, IrmNearestCheckpoint, IrmUpdate, PredictSnr
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, PoseStamped
import numpy as np
from rclpy.node import Node
from rclpy.task import Future
from visualization_msgs.msg import MarkerArray

from achord_comms_model import convert
from achord_comms_model.config import IRM_SERVER_SPECS, irm_server_config
from achord_comms_model.errors import CommsModelError
from achord_comms_model.irm import (Irm, IrmDelta, IrmNodeType, RADIO_NODE_PREFIX,  # noqa: F401
                                    split_delta, write_radio)
from achord_comms_model.irm_recorder import IrmRecorder
from achord_comms_model.mesh import MeshNodeKind
from achord_comms_model.teammate_radios import TeammateRadios

# Bad recorder inputs are counted each time and logged at most this often.
REJECT_LOG_PERIOD_S = 10.0


class IrmServerNode(Node):
    """Thin shell over `Irm`."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('irm_server', **kwargs)
        self.config = irm_server_config(declare_all(self, IRM_SERVER_SPECS))
        cfg = self.config
        self.counters = Counters()
        self._log_once = LogOnce(self.get_logger().warning)
        self.irm = Irm(origin=cfg.robot_id, now_ns=lambda: self.get_clock().now().nanoseconds,
                       config=cfg.irm)
        if cfg.base_position is not None:
            # Paths to the base (checkpoint queries, distances) need the base in the graph
            # from the start, not only once a teammate's IRM is merged.
            self.irm.upsert_node(cfg.base_id, IrmNodeType.BASE, cfg.base_position)
        self._published_version = 0
        self._markers_version = -1
        self._marker_ids = convert.MarkerIds()
        self._radios: dict[str, tuple[float, float, float]] = {}
        self._refresh_wanted = False
        self._refresh_pending: Future | None = None
        self._teammate_radios = TeammateRadios(cfg.robot_id)
        opts = qos.overriding_options()
        self._mesh_pub = self.create_publisher(MeshNodeState, 'mesh/nodes', qos.KEY,
                                               qos_overriding_options=opts)
        self._delta_pub = self.create_publisher(IrmDeltaMsg, 'irm/delta', qos.KEY,
                                                qos_overriding_options=opts)
        self._marker_pub = self.create_publisher(MarkerArray, 'irm/markers', qos.STATUS,
                                                 qos_overriding_options=opts)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.STATUS)
        self.create_subscription(IrmDeltaMsg, 'irm/delta_in', self._on_delta, qos.KEY,
                                 qos_overriding_options=opts)
        self.create_subscription(MeshNodeState, 'mesh/nodes', self._on_mesh_node, qos.KEY,
                                 qos_overriding_options=opts)
        self.create_service(IrmUpdate, 'irm/update', self._on_update)
        self.create_service(IrmGetGraph, 'irm/get_graph', self._on_get_graph)
        self.create_service(IrmNearestCheckpoint, 'irm/nearest_checkpoint', self._on_nearest)
        self._predict = self.create_client(PredictSnr, 'comms/predict_snr')
        self.create_timer(cfg.delta_period_s, self._on_delta_tick)
        self.create_timer(cfg.markers_period_s, self._on_markers_tick)
        self.recorder: IrmRecorder | None = None
        if cfg.recorder_enabled:
            self._start_recorder(opts)

    # ----------------------------------------------------------------- recorder
    def _start_recorder(self, opts: object) -> None:
        """Feed the recorder core from this robot's pose, comms, perception and NCDS."""
        self.recorder = IrmRecorder(self.irm, robot_id=self.config.robot_id,
                                    config=self.config.recorder,
                                    now_s=lambda: self.get_clock().now().nanoseconds / 1e9)
        frame = self.config.frame_id
        recorder = self.recorder
        inputs = (
            (PoseStamped, 'pose', qos.TIME_SENSITIVE,
             lambda m: recorder.on_pose(convert.pose_position(m, frame))),
            (BottleneckSnrArray, 'comms/bottleneck_snr', qos.STATUS,
             lambda m: recorder.on_bottleneck(convert.bottleneck_by_robot(m))),
            (LocalTopology, 'perception/topology', qos.STATUS,
             lambda m: recorder.on_topology(*convert.topology_from_msg(m, frame))),
            (DropIntent, 'ncds/drop_claims', qos.MISSION_CRITICAL,
             lambda m: recorder.on_drop_claim(convert.drop_claim_from_msg(m, frame))),
            (LinkStatus, 'link_status', qos.STATUS,
             lambda m: self._on_link_status(recorder, m)))
        for msg_type, topic, profile, handle in inputs:
            self.create_subscription(
                msg_type, topic,
                lambda m, topic=topic, handle=handle: self._record(topic, handle, m),
                profile, qos_overriding_options=opts)

    def _on_link_status(self, recorder: IrmRecorder, msg: LinkStatus) -> None:
        age_s = convert.peer_heard_age_s(msg, self.config.base_id)
        if age_s is not None:
            recorder.on_base_link(age_s)

    def _record(self, topic: str, handle: object, msg: object) -> None:
        try:
            handle(msg)  # type: ignore[operator]
        except CommsModelError as error:
            name = topic.replace('/', '_')
            self.counters.inc(f'recorder_rejected_{name}')
            self.get_logger().warning(
                f'{topic}: {type(error).__name__}: {error} (counted in '
                f'recorder_rejected_{name}; logged at most every {REJECT_LOG_PERIOD_S:.0f} s)',
                throttle_duration_sec=REJECT_LOG_PERIOD_S)

    # ----------------------------------------------------------------- services
    def _on_update(self, request: IrmUpdate.Request,
                   response: IrmUpdate.Response) -> IrmUpdate.Response:
        accepted = 0
        reasons: list[str] = []
        for msg in request.nodes:
            try:
                if msg.origin and convert.time_to_ns(msg.stamp) > 0:
                    accepted += self._merge_one(nodes=[convert.irm_node_from_msg(msg)],
                                                reasons=reasons, what=f"node '{msg.id}'")
                elif msg.deleted:
                    self.irm.remove_node(msg.id)
                    accepted += 1
                else:
                    kind = IrmNodeType.parse(msg.type)
                    held = self.irm.record(msg.id)
                    if kind is IrmNodeType.FRONTIER and held is not None and held.deleted:
                        # Explored for good: a late claim must not bring the frontier back.
                        raise CommsModelError('frontier was explored (tombstoned); not re-added')
                    before = self.irm.version
                    self.irm.upsert_node(msg.id, kind,
                                         (msg.position.x, msg.position.y, msg.position.z),
                                         snr_db=msg.snr_db, label=msg.label)
                    accepted += int(self.irm.version != before)
            except CommsModelError as error:
                reasons.append(f"{type(error).__name__}: node '{msg.id}': {error}")
        for edge in request.edges:
            try:
                if edge.origin and convert.time_to_ns(edge.stamp) > 0:
                    accepted += self._merge_one(edges=[convert.irm_edge_from_msg(edge)],
                                                reasons=reasons,
                                                what=f"edge '{edge.a}'-'{edge.b}'")
                elif edge.deleted:
                    self.irm.remove_edge(edge.a, edge.b)
                    accepted += 1
                else:
                    cost = None if edge.cost_m < 0 else edge.cost_m
                    self.irm.upsert_edge(edge.a, edge.b, cost_m=cost,
                                         traversable=edge.traversable)
                    accepted += 1
            except CommsModelError as error:
                reasons.append(f"{type(error).__name__}: edge '{edge.a}'-'{edge.b}': {error}")
        self.counters.inc('update_rejected', len(reasons))
        self.counters.inc('update_accepted', accepted)
        response.accepted = accepted
        response.rejected = len(reasons)
        response.rejection_reasons = reasons
        response.version = self.irm.version
        return response

    def _merge_one(self, *, reasons: list[str], what: str, nodes: tuple = (),
                   edges: tuple = ()) -> int:
        result = self.irm.merge_records(nodes, edges)
        for reason, count in result.rejected.items():
            reasons.extend([f'{reason}: {what}'] * count)
        self._announce_radios(n.id for n in nodes)
        return result.applied

    def _on_get_graph(self, request: IrmGetGraph.Request,
                      response: IrmGetGraph.Response) -> IrmGetGraph.Response:
        delta = self.irm.delta_since(min(int(request.since_version), self.irm.version))
        response.delta = convert.delta_to_msg(delta, self.config.irm.thresholds,
                                              self.get_clock().now().to_msg(),
                                              self.config.frame_id)
        return response

    def _on_nearest(self, request: IrmNearestCheckpoint.Request,
                    response: IrmNearestCheckpoint.Response) -> IrmNearestCheckpoint.Response:
        try:
            if request.closer_to_base:
                if not request.from_node:
                    raise CommsModelError('closer_to_base needs from_node (the checkpoint '
                                          'that did not work out)')
                found = self.irm.strong_checkpoint_closer_to_base(request.from_node)
            elif request.from_node:
                found = self.irm.nearest_strong_checkpoint(from_node=request.from_node)
            else:
                p = request.position
                found = self.irm.nearest_strong_checkpoint(position=(p.x, p.y, p.z))
        except CommsModelError as error:
            self.counters.inc('nearest_rejected')
            response.found = False
            response.message = f'{type(error).__name__}: {error}'
            return response
        if found is None:
            response.found = False
            response.message = 'no strong checkpoint reachable along the IRM'
            return response
        response.found = True
        response.checkpoint = convert.irm_node_to_msg(found.node, self.config.irm.thresholds)
        response.path = list(found.path)
        response.distance_m = found.distance_m
        self.counters.inc('nearest_answered')
        return response

    # ----------------------------------------------------------------- deltas
    def _on_delta(self, msg: IrmDeltaMsg) -> None:
        conversion = convert.delta_from_msg(msg)
        for reason in conversion.rejections:
            kind = reason.split(':', 1)[0]
            self.counters.inc(f'delta_rejected_{kind}')
            self._log_once(f'delta:{kind}', f'IRM delta from {msg.origin}: {reason}')
        result = self.irm.merge(conversion.delta)
        for reason, count in result.rejected.items():
            self.counters.inc(f'delta_rejected_{reason}', count)
            self._log_once(f'delta:{reason}',
                           f'IRM delta from {msg.origin}: {count} record(s) rejected: {reason} '
                           '(clock skew?)')
        self.counters.inc('deltas_merged')
        self.counters.inc('records_applied', result.applied)
        self.counters.inc('records_unchanged', result.unchanged)
        self._announce_radios(n.id for n in conversion.delta.nodes
                              if n.type is IrmNodeType.DROPPED_RADIO)

    def _announce_radios(self, node_ids: object) -> None:
        """Tell this robot's comms model about teammates' radios just merged into the IRM."""
        if not self.config.announce_teammate_radios:
            return
        changes = self._teammate_radios.changes(self.irm, node_ids)  # type: ignore[arg-type]
        stamp = self.get_clock().now().to_msg()
        for radio, position in changes:
            self._mesh_pub.publish(convert.radio_mesh_state(
                radio, position, frame_id=self.config.frame_id, stamp=stamp))
            self.counters.inc('teammate_radios_removed' if position is None
                              else 'teammate_radios_announced')

    def _on_delta_tick(self) -> None:
        if self.irm.version == self._published_version:
            self._maybe_refresh()
            self._publish_diagnostics()
            return
        delta = self.irm.delta_since(self._published_version)
        if not self.config.relay_merged:
            delta = IrmDelta(delta.origin, delta.from_version, delta.to_version,
                             tuple(n for n in delta.nodes if n.origin == self.irm.origin),
                             tuple(e for e in delta.edges if e.origin == self.irm.origin))
        self._published_version = self.irm.version
        stamp = self.get_clock().now().to_msg()
        for part in split_delta(delta, self.config.delta_max_records):
            self._delta_pub.publish(convert.delta_to_msg(
                part, self.config.irm.thresholds, stamp, self.config.frame_id))
            self.counters.inc('deltas_published')
        self._maybe_refresh()
        self._publish_diagnostics()

    # ----------------------------------------------------------------- checkpoint refresh
    def _on_mesh_node(self, msg: MeshNodeState) -> None:
        if msg.kind != MeshNodeKind.RADIO:
            return
        if not msg.id:
            self.counters.inc('mesh_node_rejected')
            return
        position = None if msg.removed else (msg.position.x, msg.position.y, msg.position.z)
        if position is not None and not all(math.isfinite(c) for c in position):
            self.counters.inc('mesh_node_rejected')
            return
        # What we announced ourselves (a teammate's radio) is already in the IRM as the
        # teammate wrote it: rewriting it would restamp it and send it round again.
        echo = self._teammate_radios.is_echo(msg.id, position)
        if echo:
            self.counters.inc('mesh_node_own_announcements')
        if position is None:
            self._radios.pop(msg.id, None)
        elif self._radios.get(msg.id) != position:
            self._radios[msg.id] = position
            self._refresh_wanted = True
        else:
            return
        if self.config.radios_as_nodes and not echo:
            write_radio(self.irm, msg.id, position)

    def _maybe_refresh(self) -> None:
        """Ask the comms model for checkpoint SNRs, asynchronously, after a radio appeared."""
        if not (self.config.refresh_enabled and self._refresh_wanted) or \
                self._refresh_pending is not None:
            return
        checkpoints = self.irm.nodes(IrmNodeType.COMMS_CHECKPOINT)
        if not checkpoints:
            self._refresh_wanted = False
            return
        if not self._predict.service_is_ready():
            self.counters.inc('refresh_waiting_for_comms_model')
            return
        self._refresh_wanted = False
        request = PredictSnr.Request(
            positions=[Point(x=n.position[0], y=n.position[1], z=n.position[2])
                       for n in checkpoints], tx_power_dbm=math.nan, noise_dbm=math.nan)
        positions = [n.position for n in checkpoints]
        future = self._predict.call_async(request)
        self._refresh_pending = future
        future.add_done_callback(lambda f: self._on_prediction(f, positions))

    def _on_prediction(self, future: Future, positions: list[tuple[float, float, float]]
                       ) -> None:
        self._refresh_pending = None
        response = future.result()
        if response is None or not response.success or \
                len(response.results) != len(positions):
            self.counters.inc('refresh_failed')
            return
        predicted = {pos: r.snr_db for pos, r in zip(positions, response.results)}

        def lookup(array: np.ndarray) -> np.ndarray:
            return np.array([predicted.get(tuple(p), math.nan) for p in array.tolist()])
        changed = self.irm.refresh_checkpoints(
            lookup, tolerance_db=self.config.refresh_tolerance_db,
            keep_better=self.config.refresh_keep_better)
        self.counters.inc('refreshes')
        self.counters.inc('checkpoints_refreshed', changed)

    # ----------------------------------------------------------------- visualization, health
    def _on_markers_tick(self) -> None:
        if self.irm.version == self._markers_version:
            return
        self._markers_version = self.irm.version
        self._marker_pub.publish(self._marker_ids.markers(
            self.irm, frame_id=self.config.frame_id, stamp=self.get_clock().now().to_msg()))

    def _publish_diagnostics(self) -> None:
        values: dict[str, object] = {
            'version': self.irm.version, 'nodes': len(self.irm.nodes()),
            'edges': len(self.irm.edges()), 'published_version': self._published_version}
        values.update(sorted(self.counters.items()))
        values.update((f'irm.{k}', v) for k, v in sorted(self.irm.counters.items()))
        if self.recorder is not None:
            values.update((f'recorder.{k}', v) for k, v in sorted(self.recorder.counters.items()))
        values.update((f'radios.{k}', v)
                      for k, v in sorted(self._teammate_radios.counters.items()))
        rejected = sum(v for k, v in self.counters.items() if 'rejected' in k)
        level = DiagnosticStatus.WARN if rejected else DiagnosticStatus.OK
        message = f'{rejected} records rejected since start' if rejected else 'ok'
        self._diag_pub.publish(convert.diagnostics(
            f'{self.get_fully_qualified_name()}: IRM', self.config.robot_id, level, message,
            values, self.get_clock().now().to_msg()))


def main(args: list[str] | None = None) -> int:
    """Run the irm_server node."""
    return run_node(IrmServerNode, args)
