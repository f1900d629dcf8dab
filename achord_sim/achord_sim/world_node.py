"""The simulated world: robots drive their routes and their radio links follow the SNR."""

from __future__ import annotations

import sys
from typing import Any

from achord_data_reporter import qos
from achord_data_reporter.entrypoint import run_node
from achord_data_reporter.param_spec import ParameterError
from achord_data_reporter.params import declare_all
from achord_comms_model.comms_class import CommsClass
from achord_sim import convert
from achord_sim.udp_channel import UdpLinkRelay
from achord_sim.world_config import make_config, STATIC_PARAMS
from achord_sim.world_state import world_at
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from visualization_msgs.msg import MarkerArray

HOST = '127.0.0.1'


class WorldNode(Node):
    """Owns one UDP relay per robot-to-base link and sets its loss and rate from the SNR."""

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
        self._ticks = 0
        self._comms: dict[str, CommsClass] = {}
        self.create_timer(self._config.update_period_s, self._update)
        self._update()
        self.get_logger().info(
            f'world with {len(self._robots)} robots; links: ' + ', '.join(
                f'{r} via udp/{self._config.links[r].relay_port}' for r in self._robots))

    def _update(self) -> None:
        now = self.get_clock().now()
        world = world_at((now.nanoseconds - self._start_ns) / 1e9, base=self._config.base,
                         routes=self._config.routes, channel=self._config.channel)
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
