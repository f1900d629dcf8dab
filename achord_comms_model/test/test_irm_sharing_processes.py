"""
Two robots' IRMs converge through their Data Reporters and MM bridges, as real processes.

Each robot is one installed bring-up process (`robot --nodes mm_bridge,data_reporter,
irm_server`) with HMAC-keyed bridges on 127.0.0.1. Each bridge binds any free port
(bind_port 0) and lists its teammate at port 9, where nobody listens, until the teammate's
announcement on /achord/peers moves it to the real port (a port picked by the test and closed
before the robot bound it could be taken meanwhile). The robots share the topic `irm_delta`
(irm/delta -> the teammate's irm/delta_in) and nothing else: their DDS topics live in different
namespaces (/achord/peers carries only addresses), so the bridges' UDP is the only way across.
Each IRM gets its own nodes through irm/update; the test waits (deadline, not a sleep) until
both hold the same records, then a tombstone written on one robot must reach the other.
"""

import json
import os
import pathlib
import subprocess
import time

from achord_common.testing import fresh_context, interrupt_all, spin_until
from achord_msgs.msg import IrmEdge, IrmNode
from achord_msgs.srv import IrmGetGraph, IrmUpdate
from geometry_msgs.msg import Point
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

ROOT = pathlib.Path(__file__).resolve().parents[2]
ROBOT = ROOT / 'install' / 'achord_bringup' / 'lib' / 'achord_bringup' / 'robot'
ROBOTS = ('spot1', 'spot2')
START_DEADLINE_S = 20.0
CONVERGE_DEADLINE_S = 15.0
NOBODY = 9  # discard: where a teammate is said to be until its announcement gives its port

pytestmark = pytest.mark.skipif(
    not os.access(ROBOT, os.X_OK),
    reason='achord_bringup robot is not installed (colcon build the workspace first)')


def _params(root, tmp_path, key_file):
    """Return the parameter file of both robots (one block per node, by full name)."""
    doc = {}
    for robot in ROBOTS:
        other = next(r for r in ROBOTS if r != robot)
        ns = f'{root}/{robot}'
        doc[f'{ns}/mm_bridge'] = {
            'robot_id': robot, 'bind_host': '127.0.0.1', 'bind_port': 0,
            'announce_period_s': 0.2, 'accept_announced_peers': False,
            'key_file': str(key_file), 'peer_ids': [other],
            f'peers.{other}.host': '127.0.0.1', f'peers.{other}.port': NOBODY,
            f'peers.{other}.rate_bytes_per_s': 1e6,
            'topic_names': ['irm_delta'], 'topics.irm_delta.data_class': 'key'}
        doc[f'{ns}/data_reporter'] = {
            'robot_id': robot, 'store_dir': str(tmp_path / f'store_{robot}'),
            'key_file': str(key_file), 'topic_names': ['irm_delta'], 'min_rto_s': 0.1,
            'topics.irm_delta.type': 'achord_msgs/msg/IrmDelta',
            'topics.irm_delta.data_class': 'key',
            'topics.irm_delta.destinations': [other],
            'topics.irm_delta.local_topic': 'irm/delta',
            'topics.irm_delta.remote_topic': 'irm/delta_in'}
        doc[f'{ns}/irm_server'] = {'robot_id': robot, 'delta_period_s': 0.2}
    path = tmp_path / 'robots.yaml'
    # JSON values are valid YAML.
    path.write_text(''.join(
        f'{name}:\n  ros__parameters:\n' +
        ''.join(f'    {k}: {json.dumps(v)}\n' for k, v in block.items())
        for name, block in doc.items()))
    return path


def _node(node_id, x, y=0.0, deleted=False):
    return IrmNode(id=node_id, type=IrmNode.TYPE_BREADCRUMB,
                   position=Point(x=float(x), y=float(y)), snr_db=25.0, deleted=deleted)


def _records(delta):
    return {(n.id, n.origin, n.stamp.sec, n.stamp.nanosec, n.deleted) for n in delta.nodes}


@pytest.fixture
def context(monkeypatch):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with fresh_context() as ctx:
        yield ctx


def test_two_robots_irms_converge_through_reporters_and_bridges(context, tmp_path):
    started = time.monotonic()
    root = f'/irm_share_{os.getpid()}'
    key = tmp_path / 'key'
    key.write_text('6b' * 32)
    params = _params(root, tmp_path, key)
    logs = {r: tmp_path / f'{r}.log' for r in ROBOTS}
    procs = {}
    for robot in ROBOTS:
        with open(logs[robot], 'w') as log:
            procs[robot] = subprocess.Popen(
                [str(ROBOT), '--nodes', 'mm_bridge,data_reporter,irm_server', '--ros-args',
                 '--params-file', str(params), '-r', f'__ns:={root}/{robot}'],
                env=dict(os.environ, PYTHONUNBUFFERED='1'), stdout=log,
                stderr=subprocess.STDOUT)
    probe = Node('irm_share_probe', namespace=root, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)

    def output():
        return '\n'.join(f'--- {r}\n{logs[r].read_text()}' for r in ROBOTS)

    def call(client, request):
        future = client.call_async(request)
        assert spin_until(executor, future.done, 10.0), 'no service answer\n' + output()
        return future.result()

    try:
        update = {r: probe.create_client(IrmUpdate, f'{r}/irm/update') for r in ROBOTS}
        graph = {r: probe.create_client(IrmGetGraph, f'{r}/irm/get_graph') for r in ROBOTS}
        assert spin_until(executor, lambda: all(
            c.service_is_ready() for c in (*update.values(), *graph.values())) and all(
            p.poll() is None for p in procs.values()), START_DEADLINE_S), \
            'robots did not come up\n' + output()
        for robot, x0 in (('spot1', 0.0), ('spot2', 100.0)):
            ids = [f'{robot}/bc/{k}' for k in range(3)]
            response = call(update[robot], IrmUpdate.Request(
                nodes=[_node(i, x0 + 5.0 * k) for k, i in enumerate(ids)],
                edges=[IrmEdge(a=a, b=b, cost_m=-1.0, traversable=True)
                       for a, b in zip(ids, ids[1:])]))
            assert response.accepted == 5 and response.rejected == 0, response

        def graphs():
            return {r: call(graph[r], IrmGetGraph.Request(since_version=0)).delta
                    for r in ROBOTS}

        def converged(expect_ids, latest):
            latest.update(graphs())
            records = [_records(latest[r]) for r in ROBOTS]
            return records[0] == records[1] and \
                {rec[0] for rec in records[0]} == expect_ids

        latest = {}
        # Each server also writes the base (base.position_m) at start; the newer one wins.
        every = {f'{r}/bc/{k}' for r in ROBOTS for k in range(3)} | {'base'}
        assert spin_until(executor, lambda: converged(every, latest), CONVERGE_DEADLINE_S,
                          step_s=0.2), f'IRMs differ: {latest}\n' + output()
        for r in ROBOTS:
            assert len(latest[r].edges) == 4
            assert {n.origin for n in latest[r].nodes} == set(ROBOTS)
        # spot2 deletes one of spot1's crumbs: the tombstone crosses back to spot1.
        call(update['spot2'], IrmUpdate.Request(nodes=[_node('spot1/bc/2', 10.0, deleted=True)]))
        assert spin_until(executor, lambda: converged(every, latest) and any(
            n.id == 'spot1/bc/2' and n.deleted and n.origin == 'spot2'
            for n in latest['spot1'].nodes), CONVERGE_DEADLINE_S, step_s=0.2), \
            f'tombstone did not cross: {latest}\n' + output()
        print(f'converged in {time.monotonic() - started:.1f} s since start')
    finally:
        executor.remove_node(probe)
        probe.destroy_node()
        codes = interrupt_all(procs, timeout_s=15)
    assert codes == {r: 0 for r in ROBOTS}, output()
    assert 'Traceback' not in output(), output()
