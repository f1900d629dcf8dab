"""The world node drives robots away, fades their links, obeys behaviours, says what it does."""

import os
import pathlib
import socket
import time

from achord_data_reporter import qos
from achord_data_reporter.param_spec import ParameterError
from achord_data_reporter.testing import fresh_context, spin_until
from achord_sim.world_node import WorldNode
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray


NS = f'/world_test_{os.getpid()}'  # other test processes on this host use other names
ROBOT = f'rover{os.getpid()}'  # /diagnostics is global: tell this test's robot apart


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
    return ['--ros-args', '--params-file', str(path), '-r', f'__ns:={NS}']


def test_robot_drives_away_and_its_link_fades(tmp_path):
    base_port, bridge_port, relay_port = _free_ports(3)
    args = _params(tmp_path, f"""
{NS}/world:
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
        probe = rclpy.create_node('probe', namespace=NS, context=context)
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
        assert {m.ns for m in marks[-1].markers} == {'base', 'robots', 'links', 'labels'}
        node.destroy_node()
    finally:
        context.try_shutdown()


def test_ports_used_twice_are_rejected_naming_the_parameter(tmp_path):
    args = _params(tmp_path, f"""
{NS}/world:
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


def test_robot_turns_back_while_returning_and_heads_out_again_when_exploring(tmp_path):
    base_port, bridge_port, relay_port = _free_ports(3)
    args = _params(tmp_path, f"""
{NS}/world:
  ros__parameters:
    robots: [{ROBOT}]
    base_bridge_port: {base_port}
    update_period_s: 0.05
    routes.{ROBOT}.waypoints: [0.0, 0.0, 1000.0, 0.0]
    routes.{ROBOT}.speed_m_s: 20.0
    links.{ROBOT}.bridge_port: {bridge_port}
    links.{ROBOT}.relay_port: {relay_port}
""")
    with fresh_context(args) as context:
        node = WorldNode(context=context)
        probe = rclpy.create_node('probe', namespace=NS, context=context)
        xs, labels, robot_status = [], [], []
        probe.create_subscription(PoseStamped, f'{ROBOT}/pose',
                                  lambda m: xs.append(m.pose.position.x), qos.TIME_SENSITIVE)
        probe.create_subscription(
            MarkerArray, 'sim/markers',
            lambda m: labels.extend(k.text for k in m.markers if k.ns == 'labels'), qos.STATUS)
        probe.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda m: robot_status.extend({v.key: v.value for v in s.values} for s in m.status
                                          if s.name == f'achord_sim: robot {ROBOT}'), qos.STATUS)
        state = probe.create_publisher(String, f'{ROBOT}/behavior/state', qos.STATUS)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(probe)

        def told(text, moving):
            """Publish a state until the robot's poses show it obeyed (bounded)."""
            end = time.monotonic() + 10.0
            while time.monotonic() < end:
                state.publish(String(data=text))
                if spin_until(executor, moving, 0.3):
                    return True
            return False

        assert spin_until(executor, lambda: xs and xs[-1] > 20.0), 'the robot never set off'
        assert told('RETURNING', lambda: len(xs) > 3 and xs[-1] < xs[-2] < xs[-3])
        turned_at = max(xs)
        assert spin_until(executor, lambda: xs[-1] < turned_at - 10.0), 'it did not drive back'
        assert spin_until(executor, lambda: any(r['mode'] == 'RETURNING' for r in robot_status))
        assert spin_until(executor, lambda: f'{ROBOT} RETURNING' in labels[-1:])
        assert told('EXPLORING', lambda: len(xs) > 3 and xs[-1] > xs[-2] > xs[-3])
        assert xs[-1] < turned_at, 'it resumed from where it was, not from the scripted spot'
        assert told('DANCING', lambda: any(r['unknown_states'] != '0' for r in robot_status[-1:]))
        assert spin_until(executor, lambda: xs[-1] > xs[-2] and robot_status[-1]['mode'] ==
                          'EXPLORING'), 'an unknown state must change nothing'
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()
