"""The world node drives a robot to its goal, places its dropped radio, and keeps the account."""

import json
import os
import pathlib
import socket
import urllib.request

from achord_common import qos
from achord_common.param_spec import ParameterError
from achord_common.testing import fresh_context, spin_until
from achord_msgs.msg import BehaviorState, IrmDelta, IrmNode, LocalTopology, MeshNodeState
from achord_sim import world_events
from achord_sim.world_node import WorldNode
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from visualization_msgs.msg import MarkerArray

NS = f'/world_test_{os.getpid()}'  # other test processes on this host use other names
ROBOT = f'rover{os.getpid()}'
WORLD = """
name: line
base: [0.0, 1.0]
tunnel_width_m: 4.0
start: portal
nodes: {portal: [0, 0], j: [40, 0], east: [200, 0], north: [40, 60]}
edges: [[portal, j], [j, east], [j, north]]
"""


def _free_ports(n, kind=socket.SOCK_DGRAM):
    socks = [socket.socket(socket.AF_INET, kind) for _ in range(n)]
    for s in socks:
        s.bind(('127.0.0.1', 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _args(tmp_path: pathlib.Path, params: str) -> list[str]:
    (tmp_path / 'line.yaml').write_text(WORLD)
    path = tmp_path / 'params.yaml'
    path.write_text(f'{NS}/world:\n  ros__parameters:\n    world_file: {tmp_path}/line.yaml\n'
                    + params)
    return ['--ros-args', '--params-file', str(path), '-r', f'__ns:={NS}']


def _one_robot(api_port, stats_path, events_path):
    """Return the parameters of a fast robot on free ports, with its account and events."""
    base_mesh, base_bridge, mesh, bridge = _free_ports(4)
    return f"""    robots: [{ROBOT}]
    update_period_s: 0.05
    radio_api_port: {api_port}
    stats_path: {stats_path}
    events_path: {events_path}
    robots_cfg.{ROBOT}.speed_m_s: 20.0
    mesh.base.mesh_port: {base_mesh}
    mesh.base.bridge_port: {base_bridge}
    mesh.{ROBOT}.mesh_port: {mesh}
    mesh.{ROBOT}.bridge_port: {bridge}
"""


def _read(path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def test_robot_drives_to_its_goal_drops_a_radio_and_the_account_says_so(tmp_path):
    (api_port,) = _free_ports(1, socket.SOCK_STREAM)
    stats_path = tmp_path / 'stats.json'
    events_path = tmp_path / 'events.jsonl'
    args = _args(tmp_path, _one_robot(api_port, stats_path, events_path))
    with fresh_context(args) as context:
        node = WorldNode(context=context)
        probe = rclpy.create_node('probe', namespace=NS, context=context)
        poses, views, marks = [], [], []
        probe.create_subscription(PoseStamped, f'{ROBOT}/pose', poses.append,
                                  qos.TIME_SENSITIVE)
        probe.create_subscription(LocalTopology, f'{ROBOT}/perception/topology', views.append,
                                  qos.STATUS)
        probe.create_subscription(MarkerArray, 'sim/markers', marks.append, qos.STATUS)
        goal = probe.create_publisher(PoseStamped, f'{ROBOT}/goal', qos.STATUS)
        mesh_nodes = probe.create_publisher(MeshNodeState, f'{ROBOT}/mesh/nodes', qos.KEY)
        behavior = probe.create_publisher(BehaviorState, f'{ROBOT}/behavior/state', qos.STATUS)
        base_delta = probe.create_publisher(IrmDelta, 'base/irm/delta', qos.KEY)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(probe)
        try:
            assert spin_until(executor, lambda: poses and views), 'no pose or perception'
            assert poses[-1].pose.position.x == pytest.approx(0.0)  # no goal: at the start
            assert views[-1].branches == 1 and len(views[-1].openings) == 1
            target = PoseStamped()
            target.header.frame_id = 'map'
            target.pose.position.x, target.pose.position.y = 41.0, 30.0  # up the branch
            goal.publish(target)
            assert spin_until(executor, lambda: poses[-1].pose.position.y > 5.0), \
                'the robot never turned up the branch towards its goal'
            assert poses[-1].pose.position.x == pytest.approx(40.0)
            assert spin_until(executor, lambda: poses[-1].pose.position.y == pytest.approx(30.0))

            radio = MeshNodeState(id=f'{ROBOT}/radio0', kind=MeshNodeState.KIND_RADIO)
            radio.position.x = 999.0  # the world ignores where the robot thinks it is
            mesh_nodes.publish(radio)
            behavior.publish(BehaviorState(robot=ROBOT, state=BehaviorState.STATE_RETURNING,
                                           reason='backlog_high', episode=1))
            checkpoint = IrmNode(id=f'{ROBOT}/cp/1', type=IrmNode.TYPE_COMMS_CHECKPOINT,
                                 origin=ROBOT)
            base_delta.publish(IrmDelta(origin='base', to_version=1, nodes=[checkpoint]))

            def account():
                doc = _read(stats_path)
                mine = doc and doc['robots'][ROBOT]
                return doc if mine and mine['radios_dropped'] == 1 and mine['rtc_episodes'] \
                    and mine['checkpoints_at_base'] == 1 else None

            assert spin_until(executor, lambda: account() is not None), _read(stats_path)
            doc = account()
            placed = {r['id']: r for r in doc['radios']}
            assert placed[f'{ROBOT}/radio0']['by'] == ROBOT
            assert (placed[f'{ROBOT}/radio0']['x'], placed[f'{ROBOT}/radio0']['y']) == \
                pytest.approx((40.0, 30.0))
            mine = doc['robots'][ROBOT]
            assert mine['radios'] == [f'{ROBOT}/radio0']
            assert mine['rtc_episodes'] == [{'episode': 1, 'reached_waiting': False,
                                             'ended_by': 'mission_end'}]
            assert mine['travelled_m'] == pytest.approx(70.0, abs=0.5)
            assert mine['max_distance_from_base_m'] > 45.0
            assert isinstance(doc['relay'], dict)

            def drawn():
                by_ns = {m.ns: m for m in marks[-1].markers} if marks else {}
                return {'tunnels', 'base', 'robots', 'labels', 'radios', 'links'} <= set(
                    by_ns) and len(by_ns['radios'].points) == 1 and by_ns['links'].points

            assert spin_until(executor, drawn), 'no markers with the radios and links'
            with urllib.request.urlopen(f'http://127.0.0.1:{api_port}/{ROBOT}',
                                        timeout=5.0) as reply:
                links = json.loads(reply.read())
            assert links['node'] == ROBOT
            assert {n['id'] for n in links['neighbors']} >= {f'{ROBOT}/radio0'}

            removed = MeshNodeState(id=f'{ROBOT}/radio0', kind=MeshNodeState.KIND_RADIO,
                                    removed=True)
            mesh_nodes.publish(removed)
            assert spin_until(executor, lambda: (_read(stats_path) or {}).get('radios') and [
                r for r in _read(stats_path)['radios']
                if r['id'] == f'{ROBOT}/radio0' and r['removed_t_s'] is not None])
        finally:
            executor.shutdown()
            node.destroy_node()
            probe.destroy_node()
        final = _read(stats_path)
        assert final is not None and final['robots'][ROBOT]['radios_dropped'] == 1
        assert not (tmp_path / 'stats.json.tmp').exists()
        events = world_events.load(events_path)  # what a replay of this run would drive
        assert [(e.kind, e.subject) for e in events] == [
            ('goal', ROBOT), ('radio', f'{ROBOT}/radio0'), ('radio_removed', f'{ROBOT}/radio0')]
        assert events[0].position == (41.0, 30.0)
        assert events[1].position == pytest.approx((40.0, 30.0)) and events[1].by == ROBOT


def test_a_replayed_run_drives_the_recorded_goals_and_drops_not_the_robots(tmp_path):
    recorded = tmp_path / 'recorded.jsonl'
    recorded.write_text('\n'.join(json.dumps(e.row()) for e in (
        world_events.goal(0.3, ROBOT, (41.0, 30.0)),
        world_events.radio(1.0, f'{ROBOT}/radio0', ROBOT, (40.0, 2.0)))) + '\n')
    stats_path, events_path = tmp_path / 'stats.json', tmp_path / 'events.jsonl'
    args = _args(tmp_path, _one_robot(0, stats_path, events_path)
                 + f'    replay_events: {recorded}\n')
    with fresh_context(args) as context:
        node = WorldNode(context=context)
        probe = rclpy.create_node('probe', namespace=NS, context=context)
        poses = []
        probe.create_subscription(PoseStamped, f'{ROBOT}/pose', poses.append,
                                  qos.TIME_SENSITIVE)
        goal = probe.create_publisher(PoseStamped, f'{ROBOT}/goal', qos.STATUS)
        mesh_nodes = probe.create_publisher(MeshNodeState, f'{ROBOT}/mesh/nodes', qos.KEY)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(probe)
        try:
            assert spin_until(executor, lambda: poses), 'no pose'
            east = PoseStamped()
            east.pose.position.x = 150.0  # the robot's own goal: not followed in a replay
            goal.publish(east)
            mesh_nodes.publish(MeshNodeState(id=f'{ROBOT}/radio5', kind=MeshNodeState.KIND_RADIO))
            assert spin_until(executor, lambda: poses[-1].pose.position.y == pytest.approx(30.0)
                              and node.stats_document()['radios']), 'the replay did not drive'
            assert poses[-1].pose.position.x == pytest.approx(40.0)
            doc = node.stats_document()
            assert [(r['id'], r['by'], r['x'], r['y']) for r in doc['radios']] == [
                (f'{ROBOT}/radio0', ROBOT, 40.0, 2.0)]
            assert spin_until(executor, lambda: node._counters['goals_not_followed'] >= 1
                              and node._counters['radio_announcements_not_followed'] >= 1)
            assert node._counters['events_replayed'] == 2
        finally:
            executor.shutdown()
            node.destroy_node()
            probe.destroy_node()
    assert [(e.kind, e.subject) for e in world_events.load(events_path)] == [
        ('goal', ROBOT), ('radio', f'{ROBOT}/radio0')]  # a replay records what it replayed


def test_a_missing_world_file_is_refused_naming_the_parameter(tmp_path):
    args = _args(tmp_path, '    robots: [a]\n')
    args[args.index('--params-file') + 1] = str(tmp_path / 'p2.yaml')
    (tmp_path / 'p2.yaml').write_text(
        f'{NS}/world:\n  ros__parameters:\n    world_file: {tmp_path}/nope.yaml\n')
    with fresh_context(args) as context:
        with pytest.raises(ParameterError, match=r"'world_file'.*nope.yaml: cannot read"):
            WorldNode(context=context)


def test_ports_used_twice_are_rejected_naming_the_parameter(tmp_path):
    args = _args(tmp_path, """    robots: [a, b]
    mesh.a.mesh_port: 7801
    mesh.b.mesh_port: 7801
""")
    with fresh_context(args) as context:
        with pytest.raises(ParameterError, match="'mesh.b.mesh_port' = 7801 is already used"):
            WorldNode(context=context)


def test_a_bad_world_file_is_refused_naming_file_and_entry(tmp_path):
    args = _args(tmp_path, '    robots: [a]\n')
    (tmp_path / 'line.yaml').write_text(WORLD.replace('[j, north]', '[j, nowhere]'))
    with fresh_context(args) as context:
        with pytest.raises(ParameterError, match=r"line.yaml: edges\[2\].*unknown node"):
            WorldNode(context=context)


@pytest.mark.parametrize('name', ['stats_path', 'events_path', 'track_path'])
def test_a_log_it_cannot_write_stops_it_at_start_up_naming_the_parameter(tmp_path, name):
    missing = tmp_path / 'no_such_dir' / 'world.json'
    args = _args(tmp_path, f'    robots: [a]\n    {name}: {missing}\n')
    with fresh_context(args) as context:
        with pytest.raises(ParameterError, match=f"'{name}' = '{missing}': cannot"):
            WorldNode(context=context)


def test_the_radio_api_request_timeout_is_a_read_only_parameter_the_server_uses(tmp_path):
    (api_port,) = _free_ports(1, socket.SOCK_STREAM)
    params = _one_robot(api_port, "''", "''") + '    radio_api_request_timeout_s: 0.2\n'
    with fresh_context(_args(tmp_path, params)) as context:
        node = WorldNode(context=context)
        try:
            assert node.get_parameter('radio_api_request_timeout_s').value == 0.2
            descriptor = node.describe_parameter('radio_api_request_timeout_s')
            assert descriptor.read_only and descriptor.description
            assert descriptor.floating_point_range[0].from_value > 0.0
            api = node._radio_api
            assert api is not None and api.request_timeout_s == 0.2
            with socket.create_connection(('127.0.0.1', api_port), timeout=30.0) as silent:
                assert silent.recv(1) == b''  # the server hung up on the silent client
            assert api.counters['timeouts'] == 1
            # ... and the count is in the mesh's /diagnostics, where a user looks.
            probe = rclpy.create_node('probe', namespace=NS, context=context)
            seen = []
            probe.create_subscription(DiagnosticArray, '/diagnostics', seen.append, qos.STATUS)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            executor.add_node(probe)

            def mesh_values():
                for status in (s for array in seen for s in array.status
                               if s.name == 'achord_sim: mesh'):
                    values = {kv.key: kv.value for kv in status.values}
                    if 'radio_api.timeouts' in values:
                        return values
                return None
            assert spin_until(executor, lambda: mesh_values() is not None), seen[-1:]
            assert mesh_values()['radio_api.timeouts'] == '1'
            executor.shutdown()
            probe.destroy_node()
        finally:
            node.destroy_node()
