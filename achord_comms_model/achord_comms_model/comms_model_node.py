"""
comms_model node: mesh positions and link measurements in, bottleneck SNR and maps out.

Topics and services (relative, so `-r __ns:=/spot1` applies):
  sub  mesh/nodes               achord_msgs/MeshNodeState   base, robots, dropped radios
  sub  link_status              achord_msgs/LinkStatus      measured SNR from the MM bridge
  sub  <pose_topic>             geometry_msgs/PoseStamped   for each id in pose_robots
  pub  comms/bottleneck_snr     achord_msgs/BottleneckSnrArray  every robot, each period
  pub  comms/connectivity_map   nav_msgs/OccupancyGrid      when base/radios change
  srv  comms/predict_snr        achord_msgs/PredictSnr      any hypothetical position
  pub  /diagnostics             diagnostic_msgs/DiagnosticArray
"""

from __future__ import annotations

import math
import time

from achord_common import qos
from achord_common.counters import Counters, LogOnce
from achord_common.data_classes import DataClass
from achord_common.entrypoint import run_node
from achord_common.param_spec import ParameterError
from achord_common.params import declare_all
from achord_msgs.msg import BottleneckSnrArray, LinkStatus, MeshNodeState
from achord_msgs.srv import PredictSnr
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rclpy.exceptions import InvalidTopicNameException
from rclpy.node import Node

from achord_comms_model import convert
from achord_comms_model.config import COMMS_MODEL_SPECS, comms_model_config
from achord_comms_model.connectivity_map import (bottleneck_grid, export_png, GridSpec)
from achord_comms_model.errors import CommsModelError
from achord_comms_model.link_poller import LinkPoller
from achord_comms_model.link_sources import (LinkReport, LinkSource, RadioApiLinkSource,
                                             SimulatedLinkSource, SourceState)
from achord_comms_model.mesh import Mesh, MeshNodeKind

# A map is big and changes rarely: reliable, latched for late subscribers, only the newest.
MAP_QOS = qos.profile_for(DataClass.KEY, {'depth': 1})


class CommsModelNode(Node):
    """Thin shell over Mesh + connectivity map + link sources."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__('comms_model', **kwargs)
        self.config = comms_model_config(declare_all(self, COMMS_MODEL_SPECS))
        cfg = self.config
        self.counters = Counters()
        self._log_once = LogOnce(self.get_logger().warning)
        self.mesh = Mesh(cfg.mesh, now=self._now_s)
        self.mesh.set_node(cfg.base_id, MeshNodeKind.BASE, cfg.base_position)
        self._map_version = -1
        self._map_grid: GridSpec | None = None
        self._map_seconds = math.nan
        self._source_state = SourceState.NEVER_POLLED
        self._source_message = ''
        opts = qos.overriding_options()
        self._bottleneck_pub = self.create_publisher(
            BottleneckSnrArray, 'comms/bottleneck_snr', qos.STATUS, qos_overriding_options=opts)
        self._map_pub = self.create_publisher(OccupancyGrid, 'comms/connectivity_map', MAP_QOS,
                                              qos_overriding_options=opts)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.STATUS)
        self.create_subscription(MeshNodeState, 'mesh/nodes', self._on_mesh_node, qos.KEY,
                                 qos_overriding_options=opts)
        self.create_subscription(LinkStatus, 'link_status', self._on_link_status, qos.STATUS,
                                 qos_overriding_options=opts)
        for robot in cfg.pose_robots:
            topic = cfg.pose_topic.replace('{id}', robot)
            try:
                self.create_subscription(
                    PoseStamped, topic, lambda msg, robot=robot: self._on_pose(robot, msg),
                    qos.TIME_SENSITIVE)
            except InvalidTopicNameException as error:
                raise ParameterError(
                    f"parameter 'pose_topic' = {cfg.pose_topic!r} with parameter 'pose_robots' "
                    f'entry {robot!r} gives {topic!r}, not a valid topic name '
                    f"({str(error).splitlines()[0].rstrip(':')})") from None
        self.create_service(PredictSnr, 'comms/predict_snr', self._on_predict)
        self._source, self._poller = self._make_link_source()
        if self._source is not None:
            self.create_timer(cfg.link_source.period_s, self._poll_simulated)
        self.create_timer(cfg.publish_period_s, self._on_tick)

    # ----------------------------------------------------------------- inputs
    def _now_s(self) -> float:
        return self.get_clock().now().nanoseconds / 1e9

    def _on_mesh_node(self, msg: MeshNodeState) -> None:
        try:
            update = convert.mesh_node_from_msg(msg)
            if update.removed:
                if update.id in {n.id for n in self.mesh.nodes()}:
                    self.mesh.remove_node(update.id)
                return
            self.mesh.set_node(update.id, update.kind, update.position,
                               tx_power_dbm=update.tx_power_dbm, noise_dbm=update.noise_dbm)
            self.counters.inc('mesh_node_updates')
        except CommsModelError as error:
            self._reject('mesh_node_rejected', f'{type(error).__name__}', str(error))

    def _on_pose(self, robot: str, msg: PoseStamped) -> None:
        p = msg.pose.position
        try:
            self.mesh.set_node(robot, MeshNodeKind.ROBOT, (p.x, p.y, p.z))
        except CommsModelError as error:
            self._reject('pose_rejected', f'{type(error).__name__}', str(error))

    def _on_link_status(self, msg: LinkStatus) -> None:
        now = self._now_s()
        for peer in msg.peers:
            if not peer.connected or not math.isfinite(peer.snr_db):
                self.counters.inc('link_status_without_snr')
                continue
            self._report_link(msg.robot, peer.peer, peer.snr_db, now)

    def _report_link(self, a: str, b: str, snr_db: float, stamp_s: float) -> None:
        try:
            self.mesh.report_link(a, b, snr_db, stamp_s)
            self.counters.inc('links_measured')
        except CommsModelError as error:
            self._reject('link_rejected', f'{type(error).__name__}', str(error))

    def _reject(self, counter: str, key: str, text: str) -> None:
        self.counters.inc(counter)
        self._log_once(f'{counter}:{key}', f'{counter}: {text} (further ones only counted)')

    # ----------------------------------------------------------------- link sources
    def _make_link_source(self) -> tuple[LinkSource | None, LinkPoller | None]:
        src = self.config.link_source
        if src.kind == 'simulated':
            return SimulatedLinkSource(self.mesh, node_id=src.node_id,
                                       shadowing_std_db=src.shadowing_std_db,
                                       rng=np.random.default_rng(src.seed),
                                       now=self._now_s), None
        if src.kind == 'radio_api':
            radio = RadioApiLinkSource(src.url, node_id=src.node_id, now=time.time,
                                       timeout_s=src.timeout_s,
                                       stale_after_s=src.stale_after_s,
                                       neighbour_ids=src.neighbour_ids)
            poller = LinkPoller(radio, period_s=src.period_s)
            poller.start()
            return None, poller
        return None, None

    def _poll_simulated(self) -> None:
        if self._source is not None:
            self._take_report(self._source.poll())

    def _take_report(self, report: LinkReport) -> None:
        self._source_state = report.state
        self._source_message = report.message
        if report.state is not SourceState.OK:
            self._reject(f'link_source_{report.state.value}', report.state.value,
                         report.message)
            return
        # Samples carry the source's clock: keep their age, stamp them on ours.
        now = self._now_s()
        for sample in report.samples:
            age = max(0.0, report.stamp_s - sample.stamp_s)
            self._report_link(sample.node_id, sample.neighbour_id, sample.snr_db, now - age)
        # The table is complete: whom our radio does not list, it does not hear.
        me = self.config.link_source.node_id
        try:
            self.mesh.report_no_link(me, report.neighbours_of(me), now)
        except CommsModelError as error:
            self._reject('no_link_rejected', type(error).__name__, str(error))

    # ----------------------------------------------------------------- outputs
    def _on_tick(self) -> None:
        if self._poller is not None:
            report = self._poller.take()
            if report is not None:
                self._take_report(report)
        stamp = self.get_clock().now().to_msg()
        routes = self.mesh.routes()
        self._bottleneck_pub.publish(convert.routes_to_msg(
            routes, self.config.thresholds, stamp, self.config.map.frame_id))
        if self.config.map.enabled and self.mesh.infrastructure_version != self._map_version:
            self._publish_map(stamp)
        self._publish_diagnostics(stamp)

    def _publish_map(self, stamp: object) -> None:
        cfg = self.config.map
        started = time.perf_counter()
        pos, bottleneck, tx, noise = self.mesh.relay_bottlenecks()
        if len(pos) == 0 and self._map_grid is not None:
            # No base: nothing is known. The map is latched, so the last one must be replaced
            # (by the same area, all -1) or it would go on showing comms around the old base.
            grid = self._map_grid
        else:
            try:
                grid = GridSpec.covering(pos, resolution_m=cfg.resolution_m,
                                         margin_m=cfg.margin_m, z_m=cfg.z_m,
                                         max_cells=cfg.max_cells)
            except CommsModelError as error:
                self._reject('map_skipped', 'grid', str(error))
                self._map_version = self.mesh.infrastructure_version
                return
        self._map_grid = grid
        mesh_cfg = self.config.mesh
        snr = bottleneck_grid(grid, pos, bottleneck, model=mesh_cfg.model,
                              relay_tx_power_dbm=tx, relay_noise_dbm=noise,
                              tx_power_dbm=mesh_cfg.default_tx_power_dbm,
                              noise_dbm=mesh_cfg.default_noise_dbm)
        self._map_pub.publish(convert.occupancy_grid(
            grid, cfg.scaling.to_occupancy(snr), frame_id=cfg.frame_id, stamp=stamp))
        if cfg.png_path:
            try:
                export_png(cfg.png_path, snr, thresholds=self.config.thresholds, grid=grid,
                           relay_positions=pos)
            except OSError as error:
                self._reject('map_png_failed', 'png', f'{cfg.png_path}: {error}')
        self._map_version = self.mesh.infrastructure_version
        self._map_seconds = time.perf_counter() - started
        self.counters.inc('maps_published')

    def _on_predict(self, request: PredictSnr.Request,
                    response: PredictSnr.Response) -> PredictSnr.Response:
        points = [(p.x, p.y, p.z) for p in request.positions]
        try:
            routes = self.mesh.routes_at(np.array(points, dtype=np.float64).reshape(-1, 3),
                                         tx_power_dbm=request.tx_power_dbm,
                                         noise_dbm=request.noise_dbm)
        except CommsModelError as error:
            self.counters.inc('predict_rejected')
            response.success = False
            response.message = str(error)
            return response
        response.success = True
        response.results = [convert.route_to_msg(r, self.config.thresholds) for r in routes]
        self.counters.inc('predictions', len(routes))
        return response

    def _publish_diagnostics(self, stamp: object) -> None:
        kinds = {kind: 0 for kind in MeshNodeKind}
        for node in self.mesh.nodes():
            kinds[node.kind] += 1
        values: dict[str, object] = {f'{k.name.lower()}s': n for k, n in kinds.items()}
        values.update(infrastructure_version=self.mesh.infrastructure_version,
                      map_compute_s=f'{self._map_seconds:.4f}',
                      link_source=self.config.link_source.kind,
                      link_source_state=self._source_state.value)
        values.update(sorted(self.counters.items()))
        values.update((f'mesh.{k}', v) for k, v in sorted(self.mesh.counters.items()))
        if self._source is not None:
            values.update((f'source.{k}', v) for k, v in sorted(self._source.counters.items()))
        if self._poller is not None:
            values.update((f'source.{k}', v) for k, v in sorted(self._poller.counters().items()))
        problems = []
        if kinds[MeshNodeKind.BASE] == 0:
            problems.append(f"no base '{self.config.base_id}' in the mesh (removed on "
                            'mesh/nodes): every bottleneck SNR is unknown')
        if self.config.link_source.kind != 'none' and self._source_state not in (
                SourceState.OK, SourceState.NEVER_POLLED):
            problems.append(f'link source {self._source_state.value}: {self._source_message}')
        level, message = (DiagnosticStatus.WARN, '; '.join(problems)) if problems \
            else (DiagnosticStatus.OK, 'ok')
        self._diag_pub.publish(convert.diagnostics(
            f'{self.get_fully_qualified_name()}: comms model', self.config.robot_id, level,
            message, values, stamp))

    def destroy_node(self) -> None:
        """Stop the radio poller thread before the node goes."""
        if self._poller is not None:
            self._poller.stop()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the comms_model node."""
    return run_node(CommsModelNode, args)
