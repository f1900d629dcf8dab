"""
The simulated world: robots drive their routes and their radio links follow the SNR.

Each robot obeys its return-to-comms behaviour ({robot}/behavior/state), as its navigation
would: RETURNING drives it back along its path towards the base, EXPLORING resumes its route.
"""

from __future__ import annotations

import math
import sys
from typing import Any

from achord_data_reporter import qos
from achord_data_reporter.entrypoint import run_node
from achord_data_reporter.param_spec import ParameterError
from achord_data_reporter.params import declare_all
from achord_comms_model.comms_class import CommsClass
from achord_sim import convert
from achord_sim.motion import BEHAVIOR_STATES, ModeChange, RouteMotion
from achord_sim.udp_channel import UdpLinkRelay
from achord_sim.world_config import make_config, STATIC_PARAMS
from achord_sim.world_state import world_with
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

HOST = '127.0.0.1'


class WorldNode(Node):
    """Moves each robot as its behaviour says; sets each link's loss and rate from its SNR."""

    def __init__(self, **node_options: Any) -> None:
        super().__init__('world', **node_options)
        values = declare_all(self, STATIC_PARAMS)
        self._config = make_config(values, lambda specs: declare_all(self, specs))
        self._robots = list(self._config.routes)
        base_addr = (HOST, self._config.base_bridge_port)
        self._relays = {}
        try:
            for i, robot in enumerate(self._robots):
                ports = self._config.links[robot]
                self._relays[robot] = UdpLinkRelay(
                    (HOST, ports.robot_port), base_addr, seed=self._config.seed + i,
                    host=HOST, port=ports.relay_port).start()
        except OSError as error:
            for relay in self._relays.values():
                relay.stop()
            raise ParameterError(f"parameter 'links.{robot}.relay_port' = {ports.relay_port}: "
                                 f'cannot open the simulated link: {error}') from None
        self._poses = {r: self.create_publisher(PoseStamped, f'{r}/pose', qos.TIME_SENSITIVE)
                       for r in self._robots}
        self._markers = self.create_publisher(MarkerArray, 'sim/markers', qos.STATUS)
        self._diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', qos.STATUS)
        self._start_ns = self.get_clock().now().nanoseconds
        self._motions = {r: RouteMotion(self._config.routes[r]) for r in self._robots}
        for robot in self._robots:
            self.create_subscription(String, f'{robot}/behavior/state',
                                     lambda msg, robot=robot: self._on_state(robot, msg.data),
                                     qos.STATUS)
        self._ticks = 0
        self._comms: dict[str, CommsClass] = {}
        self.create_timer(self._config.update_period_s, self._update)
        self._update()
        self.get_logger().info(
            f'world with {len(self._robots)} robots; links: ' + ', '.join(
                f'{r} via udp/{self._config.links[r].relay_port}' for r in self._robots))

    def _elapsed_s(self) -> float:
        return (self.get_clock().now().nanoseconds - self._start_ns) / 1e9

    def _on_state(self, robot: str, text: str) -> None:
        motion = self._motions[robot]
        motion.step(self._elapsed_s())  # the time before the message ran in the old mode
        seen_unknown = motion.unknown_states
        change = motion.behavior_state(text)
        if change is not None:
            self._log_change(robot, change)
        elif motion.unknown_states and not seen_unknown:
            self.get_logger().warning(
                f'{robot}/behavior/state {text!r} is not one of '
                f'{", ".join(BEHAVIOR_STATES)}: ignored (further ones are only counted in '
                '/diagnostics)')

    def _log_change(self, robot: str, change: ModeChange) -> None:
        state = change.state
        distance = math.dist(state.position, self._config.base)
        self.get_logger().info(
            f'{robot} {change.previous.value} -> {change.mode.value}: {change.summary} at '
            f'{distance:.0f} m from the base ({state.progress_m:.0f} m along its route, '
            f'{state.leg.value} leg)')

    def _update(self) -> None:
        now = self.get_clock().now()
        t_s = (now.nanoseconds - self._start_ns) / 1e9
        for motion in self._motions.values():
            motion.step(t_s)
        world = world_with(t_s, {r: m.state() for r, m in self._motions.items()},
                           base=self._config.base, channel=self._config.channel)
        stamp = now.to_msg()
        for robot, link in world.links.items():
            self._relays[robot].set_quality(loss=link.loss,
                                            rate_bytes_per_s=link.rate_bytes_per_s)
            if self._comms.get(robot) != link.comms:
                self._comms[robot] = link.comms
                self.get_logger().info(
                    f'link {robot}-{self._config.base_id}: {link.comms.name.lower()} comms '
                    f'at {link.distance_m:.0f} m (SNR {link.snr_db:.1f} dB, loss '
                    f'{link.loss:.0%}, {link.rate_bytes_per_s / 1000:.0f} kB/s)')
            self._poses[robot].publish(convert.pose(world.positions[robot], stamp))
        self._ticks += 1
        if self._ticks % max(1, round(1.0 / self._config.update_period_s)) == 0:
            self._markers.publish(convert.markers(world, self._config.base, self._robots, stamp))
            diag = DiagnosticArray()
            diag.header.stamp = stamp
            for robot, link in world.links.items():
                relay = self._relays[robot]
                counters = {robot if addr[1] == self._config.links[robot].robot_port
                            else self._config.base_id: air.counters
                            for addr, air in relay.directions.items()}
                diag.status.append(convert.link_diagnostic(
                    f'{robot}-{self._config.base_id}', link, counters))
                diag.status.append(convert.robot_diagnostic(
                    robot, world.motions[robot], link.distance_m))
            self._diagnostics.publish(diag)

    def destroy_node(self) -> None:
        """Stop the relays with the node."""
        for relay in getattr(self, '_relays', {}).values():
            relay.stop()
        super().destroy_node()


def main(args=None) -> int:
    """Run the simulated world."""
    return run_node(WorldNode, args)


if __name__ == '__main__':
    sys.exit(main(sys.argv))
