"""The world node drives robots away, fades their links, and publishes what it does."""

import pathlib
import socket
import time

from achord_data_reporter import qos
from achord_data_reporter.param_spec import ParameterError
from achord_sim.world_node import WorldNode
from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from visualization_msgs.msg import MarkerArray


def _free_ports(n):
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(('127.0.0.1', 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _params(tmp_path: pathlib.Path, text: str) -> list[str]:
    path = tmp_path / 'world.yaml'
    path.write_text(text)
    return ['--ros-args', '--params-file', str(path), '-r', '__ns:=/world_test']


def test_robot_drives_away_and_its_link_fades(tmp_path):
    base_port, bridge_port, relay_port = _free_ports(3)
    args = _params(tmp_path, f"""
/world_test/world:
  ros__parameters:
    robots: [rover]
    base_bridge_port: {base_port}
    update_period_s: 0.05
    routes.rover.waypoints: [0.0, 0.0, 1000.0, 0.0]
    routes.rover.speed_m_s: 50.0
    links.rover.bridge_port: {bridge_port}
    links.rover.relay_port: {relay_port}
""")
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    try:
        node = WorldNode(context=context)
        probe = rclpy.create_node('probe', namespace='/world_test', context=context)
        poses, marks = [], []
        probe.create_subscription(PoseStamped, 'rover/pose', poses.append, qos.TIME_SENSITIVE)
        probe.create_subscription(MarkerArray, 'sim/markers', marks.append, qos.STATUS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(probe)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not (
                poses and poses[-1].pose.position.x > 120.0 and marks):
            executor.spin_once(timeout_sec=0.05)
        assert poses and poses[-1].pose.position.x > 120.0, 'the robot never drove away'
        relay = node._relays['rover']
        assert all(air.rate_bytes_per_s == 0.0 for air in relay.directions.values())
        assert {m.ns for m in marks[-1].markers} == {'base', 'robots', 'links'}
        node.destroy_node()
    finally:
        context.try_shutdown()


def test_ports_used_twice_are_rejected_naming_the_parameter(tmp_path):
    args = _params(tmp_path, """
/world_test/world:
  ros__parameters:
    robots: [a, b]
    links.a.bridge_port: 7601
    links.a.relay_port: 7602
    links.b.bridge_port: 7601
    links.b.relay_port: 7603
""")
    context = rclpy.Context()
    rclpy.init(args=args, context=context)
    try:
        with pytest.raises(ParameterError, match="'links.b.bridge_port' = 7601 is already used"):
            WorldNode(context=context)
    finally:
        context.try_shutdown()
