"""
The simulated world: robots drive the tunnels to their goals; the radio mesh follows the rock.

Each update the world moves every robot towards the newest goal its goal arbiter published
(`<r>/goal`), publishes where it is (`<r>/pose`) and what it sees (`<r>/perception/topology`),
and rebuilds the mesh snapshot from the base, robot and dropped-radio positions; the mesh relay
forwards every bridge datagram hop by hop over it and the radio API serves its links. A radio
becomes a relay where its robot truly is when the robot's NCDS announces it on `<r>/mesh/nodes`.
Every goal taken and radio placed or removed is written with its world time to `events_path`;
with `replay_events` the world replays such a file instead (robots drive the recorded goals,
radios fall where they fell) and only counts what the robots now ask for, so two runs can
share one radio channel (`world_events`). Behaviour states, dispenser status and the
checkpoints reaching the base's IRM feed the mission's account, written as JSON to
`stats_path` every second and at shutdown:

    {"t_s": float,
     "robots": {r: {"radios_dropped": int, "radios": [id], "jams": int,
                    "skipped_for_teammate": int, "backtracks": int,
                    "rtc_episodes": [{"episode": int, "reached_waiting": bool,
                                      "ended_by": str}],
                    "checkpoints_at_base": int, "max_hops_to_base": int,
                    "max_distance_from_base_m": float, "travelled_m": float,
                    "time_with_route_to_base_s": float}},
     "radios": [{"id", "by", "x", "y", "t_s", "removed_t_s"}],
     "relay": MeshRelay.stats()}
"""

from __future__ import annotations

import json
import math
import os
import sys
from typing import Any

from achord_common import qos
from achord_common.entrypoint import run_node
from achord_common.param_spec import ParameterError
from achord_common.params import declare_all
from achord_msgs.msg import BehaviorState, IrmDelta, LocalTopology, MeshNodeState, NcdsStatus
from achord_msgs.names import behavior_state_name
from achord_sim import convert, world_events
from achord_sim.mesh_channel import build_snapshot, MeshSnapshot
from achord_sim.mesh_relay import Endpoint, MeshRelay
from achord_sim.mission_stats import announcer_places, max_hops_to_base, MissionStats
from achord_sim.motion import GoalMotion
from achord_sim.perception import perceive
from achord_sim.radio_api import RadioApiServer
from achord_sim.run_log import JsonLines
from achord_sim.world_config import make_config, STATIC_PARAMS
from achord_sim.world_state import mesh_members, world_with
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

HOST = '127.0.0.1'


class WorldNode(Node):
    """Drives robots to their goals, places dropped radios, runs the mesh channel."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('world', **node_options)
        values = declare_all(self, STATIC_PARAMS)
        self._config = config = make_config(values, lambda specs: declare_all(self, specs))
        self._world = config.world
        self._robots = list(config.robots)
        self._base_id = config.base_id
        self._start_ns = self.get_clock().now().nanoseconds
        self._motions = {r: GoalMotion(self._world, speed_m_s=c.speed_m_s, start_s=c.start_s)
                         for r, c in config.robots.items()}
        self._behaviors: dict[str, str] = {}
        self._stats = MissionStats(self._robots, base=self._world.base)
        self._counters = {'goals': 0, 'radios_placed': 0, 'radios_removed': 0,
                          'radio_announcements_ignored': 0, 'unknown_behavior_states': 0,
                          'irm_deltas_at_base': 0, 'stats_writes': 0, 'stats_write_errors': 0,
                          'goals_not_followed': 0, 'radio_announcements_not_followed': 0,
                          'events_replayed': 0}
        # Replaying an earlier run: its goals and radios, not the robots', shape the world.
        self._replay = world_events.Replay(config.replay) if config.replay else None
        self._events = JsonLines(config.events_path or None)
        self._track = JsonLines(config.track_path or None)
        for name, log in (('events_path', self._events), ('track_path', self._track)):
            if log.errors:  # a replay or the mission's metrics would silently lack it
                raise ParameterError(f"parameter '{name}' = {str(log.path)!r}: cannot open it "
                                     'for appending')
        if not self._write_stats(0.0, {}):
            raise ParameterError(f"parameter 'stats_path' = {config.stats_path!r}: cannot "
                                 'write it')
        self._snapshot: MeshSnapshot = self._build_snapshot()
        self._relay: MeshRelay | None = None
        self._radio_api: RadioApiServer | None = None
        self._start_channel()
        self._poses = {r: self.create_publisher(PoseStamped, f'{r}/pose', qos.TIME_SENSITIVE)
                       for r in self._robots}
        self._topology = {r: self.create_publisher(LocalTopology, f'{r}/perception/topology',
                                                   qos.STATUS) for r in self._robots}
        self._markers = self.create_publisher(MarkerArray, 'sim/markers', qos.STATUS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', qos.STATUS)
        for robot in self._robots:
            self.create_subscription(PoseStamped, f'{robot}/goal',
                                     lambda m, r=robot: self._on_goal(r, m), qos.STATUS)
            self.create_subscription(MeshNodeState, f'{robot}/mesh/nodes',
                                     lambda m, r=robot: self._on_mesh_node(r, m), qos.KEY)
            self.create_subscription(BehaviorState, f'{robot}/behavior/state',
                                     lambda m, r=robot: self._on_behavior(r, m), qos.STATUS)
            self.create_subscription(NcdsStatus, f'{robot}/ncds/status',
                                     lambda m, r=robot: self._on_ncds(r, m), qos.STATUS)
        self.create_subscription(IrmDelta, f'{self._base_id}/irm/delta', self._on_base_delta,
                                 qos.KEY)
        self._ticks = 0
        self._per_second = max(1, round(1.0 / config.update_period_s))
        self.create_timer(config.update_period_s, self._update)
        self._update()
        api = (f'radio API http://{HOST}:{config.radio_api_port}/<member>'
               if self._radio_api is not None else 'no radio API')
        self.get_logger().info(
            f"world '{self._world.name}' ({self._world.length_m:.0f} m of tunnel, "
            f'{len(self._world.nodes)} nodes) with {len(self._robots)} robots; mesh: '
            + ', '.join(f'{m} at udp/{p.mesh_port} -> bridge udp/{p.bridge_port}'
                        for m, p in config.ports.items()) + f'; {api}')

    # --- set-up ---------------------------------------------------------------------------
    def _start_channel(self) -> None:
        config = self._config
        endpoints = {m: Endpoint(p.mesh_port, p.bridge_port) for m, p in config.ports.items()}
        try:
            self._relay = MeshRelay(endpoints, seed=config.seed, host=HOST)
            self._relay.start()
            self._relay.set_snapshot(self._snapshot)
        except OSError as error:
            self._stop_channel()
            raise ParameterError(
                "parameters 'mesh.*.mesh_port': cannot open the simulated mesh: "
                f'{error}') from None
        if config.radio_api_port:
            try:
                self._radio_api = RadioApiServer(
                    lambda: self._snapshot, host=HOST, port=config.radio_api_port,
                    request_timeout_s=config.radio_api_request_timeout_s)
                self._radio_api.start()
            except OSError as error:
                self._stop_channel()
                raise ParameterError(
                    f"parameter 'radio_api_port' = {config.radio_api_port}: cannot serve "
                    f'the radio API: {error}') from None

    def _stop_channel(self) -> None:
        for part in (self._radio_api, self._relay):
            if part is not None:
                part.stop()
        self._radio_api = self._relay = None

    # --- inputs ---------------------------------------------------------------------------
    def _elapsed_s(self) -> float:
        return (self.get_clock().now().nanoseconds - self._start_ns) / 1e9

    def _on_goal(self, robot: str, msg: PoseStamped) -> None:
        goal = (msg.pose.position.x, msg.pose.position.y)
        if not all(math.isfinite(v) for v in goal):
            return
        self._counters['goals'] += 1
        if self._replay is not None:
            self._counters['goals_not_followed'] += 1
            return
        self._apply(world_events.goal(self._elapsed_s(), robot, goal))

    def _on_mesh_node(self, robot: str, msg: MeshNodeState) -> None:
        if msg.kind != MeshNodeState.KIND_RADIO or not msg.id:
            return
        if not announcer_places(msg.id, robot, self._motions, base=self._base_id):
            self._counters['radio_announcements_ignored'] += 1
            return
        if self._replay is not None:
            self._counters['radio_announcements_not_followed'] += 1
            return
        t_s = self._elapsed_s()
        if msg.removed:
            self._apply(world_events.radio_removed(t_s, msg.id))
            return
        position = self._motions[robot].step(t_s)  # it falls where the robot truly is
        self._apply(world_events.radio(t_s, msg.id, robot, position))

    def _apply(self, event: world_events.WorldEvent) -> None:
        """Make an event (live or replayed) happen, and record it for a later replay."""
        if event.kind == 'goal':
            assert event.position is not None
            self._motions[event.subject].set_goal(event.position, event.t_s)
        elif event.kind == 'radio_removed':
            if not self._stats.on_radio_removed(event.subject, event.t_s):
                return
            self._counters['radios_removed'] += 1
            self._rebuild()
            self.get_logger().info(f'radio {event.subject} left the mesh')
        else:
            assert event.position is not None
            if not self._stats.on_radio_placed(event.subject, event.by, event.position,
                                               event.t_s):
                return
            self._counters['radios_placed'] += 1
            self._rebuild()
            x, y = event.position
            self.get_logger().info(
                f'{event.by} dropped radio {event.subject} at ({x:.1f}, {y:.1f}), '
                f'{math.dist(event.position, self._world.base):.0f} m from the base')
        self._events.write(event.row())
        self._events.flush()

    def _on_behavior(self, robot: str, msg: BehaviorState) -> None:
        name = behavior_state_name(msg.state)
        if name is None:
            self._counters['unknown_behavior_states'] += 1
            return
        if self._behaviors.get(robot) != name:
            self.get_logger().info(f'{robot} {name} ({msg.reason or "start"}, episode '
                                   f'{msg.episode})')
        self._behaviors[robot] = name
        self._stats.on_behavior(robot, name, msg.reason, msg.episode)

    def _on_ncds(self, robot: str, msg: NcdsStatus) -> None:
        self._stats.on_ncds(robot, jams=msg.jams, skipped_for_teammate=msg.skipped_for_teammate,
                            backtracks=msg.backtracks)

    def _on_base_delta(self, msg: IrmDelta) -> None:
        self._counters['irm_deltas_at_base'] += 1
        self._stats.on_irm_nodes(
            (n.id, n.type, (n.stamp.sec * 10**9 + n.stamp.nanosec, n.origin), n.deleted)
            for n in msg.nodes)

    # --- the update -----------------------------------------------------------------------
    def _build_snapshot(self) -> MeshSnapshot:
        members = mesh_members(self._base_id, self._world.base,
                               {r: m.position for r, m in self._motions.items()},
                               self._stats.live_radios())
        return build_snapshot(members, channel=self._config.channel,
                              snr_db=self._world.snr_db,
                              saturation_snr_db=self._config.saturation_snr_db,
                              leaves=frozenset() if self._config.robots_relay
                              else frozenset(self._motions))

    def _rebuild(self) -> None:
        self._snapshot = self._build_snapshot()
        if self._relay is not None:
            self._relay.set_snapshot(self._snapshot)

    def _update(self) -> None:
        if not self.context.ok():
            return  # shutting down: publishers are gone, destroy_node writes the account
        now = self.get_clock().now()
        t_s = (now.nanoseconds - self._start_ns) / 1e9
        if self._replay is not None:
            # Each at its own time: a goal re-plans from where the robot was then.
            for event in self._replay.due(t_s):
                self._counters['events_replayed'] += 1
                self._apply(event)
        for motion in self._motions.values():
            motion.step(t_s)
        self._rebuild()
        motions = {r: m.state() for r, m in self._motions.items()}
        world = world_with(t_s, motions, base_id=self._base_id, base=self._world.base,
                           radios=self._stats.live_radios(), snapshot=self._snapshot,
                           behaviors=self._behaviors)
        self._stats.on_tick(t_s, world.positions,
                            {r: s.travelled_m for r, s in motions.items()},
                            {r: route.up for r, route in world.to_base.items()})
        stamp = now.to_msg()
        for robot in self._robots:
            position = world.positions[robot]
            self._poses[robot].publish(convert.pose(position, stamp))
            view = perceive(self._world, position,
                            sensing_range_m=self._config.sensing_range_m)
            self._topology[robot].publish(convert.topology(robot, view, stamp))
        self._ticks += 1
        if self._ticks % self._per_second == 0:
            self._markers.publish(convert.markers(world, self._robots, stamp, self._world))
            relay_stats = self._relay_stats()
            diag = DiagnosticArray()
            diag.header.stamp = stamp
            for robot in self._robots:
                diag.status.append(convert.route_diagnostic(self._base_id,
                                                            world.to_base[robot]))
                diag.status.append(convert.robot_diagnostic(
                    robot, motions[robot], world.behaviors[robot],
                    world.to_base[robot].distance_m))
            counters = dict(self._counters)
            if self._radio_api is not None:
                counters.update((f'radio_api.{k}', v)
                                for k, v in sorted(self._radio_api.counts().items()))
            diag.status.append(convert.mesh_diagnostic(world, relay_stats, counters))
            self._diagnostics.publish(diag)
            self._write_stats(t_s, relay_stats)
            self._track.write(track_row(now.nanoseconds / 1e9, world, relay_stats))
            self._track.flush()

    def _relay_stats(self) -> dict[str, Any]:
        return dict(self._relay.stats()) if self._relay is not None else {}

    def stats_document(self) -> dict[str, Any]:
        """Return the mission's account as of now (what stats_path holds)."""
        relay_stats = self._relay_stats()
        return self._stats.snapshot(self._elapsed_s(), relay_stats,
                                    max_hops_to_base(relay_stats, self._robots, self._base_id))

    def _write_stats(self, t_s: float, relay_stats: dict[str, Any]) -> bool:
        """Write the account to stats_path (if any); return False when it failed."""
        path = self._config.stats_path
        if not path:
            return True
        doc = self._stats.snapshot(t_s, relay_stats,
                                   max_hops_to_base(relay_stats, self._robots, self._base_id))
        tmp = f'{path}.tmp'
        try:
            with open(tmp, 'w', encoding='utf-8') as stream:
                json.dump(doc, stream, indent=1, default=str)
            os.replace(tmp, path)
            self._counters['stats_writes'] += 1
        except OSError as error:
            if not self._counters['stats_write_errors']:
                self.get_logger().error(f"cannot write stats_path '{path}': {error}")
            self._counters['stats_write_errors'] += 1
            return False
        return True

    def destroy_node(self) -> None:
        """Write the final account, then stop the mesh with the node."""
        if hasattr(self, '_stats') and hasattr(self, '_config'):
            self._write_stats(self._elapsed_s(), self._relay_stats())
        if hasattr(self, '_relay'):
            self._stop_channel()
        if hasattr(self, '_track'):
            self._track.close()
        if hasattr(self, '_events'):
            self._events.close()
        super().destroy_node()


def track_row(t: float, world: Any, relay_stats: dict[str, Any]) -> dict[str, Any]:
    """Return one world_track.jsonl row (see achord_sim.run_log) for the world now."""
    base = world.base_id
    pairs = relay_stats.get('pairs', {})
    rx = sum(int(p.get('delivered_bytes', 0)) for p in pairs.values() if p.get('dst') == base)
    tx = sum(int(p.get('delivered_bytes', 0)) for p in pairs.values() if p.get('src') == base)
    return {
        't': round(t, 3), 't_s': round(world.t_s, 3), 'base_id': base,
        'base': [world.base[0], world.base[1]],
        'positions': {r: [round(p[0], 2), round(p[1], 2)] for r, p in world.positions.items()},
        'routes': {r: {'hops': route.hops,
                       'snr_db': round(route.bottleneck_snr_db, 2) if route.up else None}
                   for r, route in world.to_base.items()},
        'radios': {r: [round(p[0], 2), round(p[1], 2)] for r, p in world.radios.items()},
        'links': [[link.a, link.b, round(link.snr_db, 1)] for link in world.links],
        'behaviors': dict(world.behaviors), 'base_rx_bytes': rx, 'base_tx_bytes': tx}


def main(args=None) -> int:
    """Run the simulated world."""
    return run_node(WorldNode, args)


if __name__ == '__main__':
    sys.exit(main(sys.argv))
