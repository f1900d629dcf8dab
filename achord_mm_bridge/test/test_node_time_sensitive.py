"""Time-sensitive topics cross bridge nodes over 127.0.0.1: republished, relayed, refused."""

from achord_common import qos
from achord_common.param_spec import ParameterError
from achord_common.testing import spin_until
from achord_mm_bridge.node import BridgeNode
from geometry_msgs.msg import PoseStamped
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import UInt8MultiArray
from test_node import NOBODY, _port_of

POSE = 'geometry_msgs/msg/PoseStamped'


def _bridge(ctx, ns, robot, peers, key_file, *, topics=(), via=None):
    """
    Make a bridge node on any free port.

    `peers` = [(id, port)], `topics` = [(name, type, destinations)]. A peer's port not known
    yet (NOBODY) its announcement gives; a bridge with `via` does not take the robot it
    reaches through a relay as a direct peer from its announcement.
    """
    values = {'robot_id': robot, 'bind_host': '127.0.0.1', 'bind_port': 0,
              'key_file': str(key_file), 'announce_period_s': 0.1, 'status_period_s': 0.2,
              'accept_announced_peers': via is None,
              'peer_ids': [p for p, _ in peers] + ([via[0]] if via else []),
              'topic_names': [name for name, _, _ in topics]}
    for peer, peer_port in peers:
        values[f'peers.{peer}.host'] = '127.0.0.1'
        values[f'peers.{peer}.port'] = peer_port
    if via:
        values[f'peers.{via[0]}.via'] = via[1]
    for name, type_name, destinations in topics:
        values.update({f'topics.{name}.data_class': 'time-sensitive',
                       f'topics.{name}.type': type_name,
                       f'topics.{name}.rate_bytes_per_s': 50_000.0})
        if destinations:
            values[f'topics.{name}.destinations'] = destinations
    return BridgeNode(context=ctx, namespace=ns, parameter_overrides=[
        Parameter(k, value=v) for k, v in values.items()])


def _publish_until(executor, publisher, make, done, *, deadline_s=30.0) -> int:
    """Publish make(i) every spin step until done(); return how many were published."""
    count = 0

    def step() -> bool:
        nonlocal count
        count += 1
        publisher.publish(make(count))
        return done()
    assert spin_until(executor, step, deadline_s, step_s=0.01)
    return count


def _pose(i: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp.sec = i
    msg.pose.position.x = float(i)
    return msg


def _run(nodes, ctx):
    executor = SingleThreadedExecutor(context=ctx)
    for node in nodes:
        executor.add_node(node)
    return executor


def _close(executor, nodes):
    for node in nodes:
        executor.remove_node(node)
        node.destroy_node()


def test_samples_are_republished_at_the_receiver_newest_only_and_never_resent(ctx, key_file):
    a = _bridge(ctx, '/mmt_ts_a', 'tsalpha', [('tsbravo', NOBODY)], key_file,
                topics=[('pose', POSE, ['tsbravo']),
                        ('blob', 'std_msgs/msg/UInt8MultiArray', ['tsbravo'])])
    b = _bridge(ctx, '/mmt_ts_b', 'tsbravo', [('tsalpha', _port_of(a))], key_file,
                topics=[('pose', POSE, []), ('blob', 'std_msgs/msg/UInt8MultiArray', [])])
    probe = rclpy.create_node('mmt_ts_probe', context=ctx)
    nodes = (a, b, probe)
    executor = _run(nodes, ctx)
    got: list[PoseStamped] = []
    probe.create_subscription(PoseStamped, '/mmt_ts_b/tsalpha/pose', got.append,
                              qos.TIME_SENSITIVE)
    pub = probe.create_publisher(PoseStamped, '/mmt_ts_a/pose', qos.TIME_SENSITIVE)
    big = probe.create_publisher(UInt8MultiArray, '/mmt_ts_a/blob', qos.TIME_SENSITIVE)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0
                          and big.get_subscription_count() > 0
                          and a.transport.engine.links['tsbravo'].liveness.connected)
        published = _publish_until(executor, pub, _pose, lambda: len(got) >= 20)
        stamps = [m.header.stamp.sec for m in got]
        assert stamps == sorted(set(stamps)) and stamps[-1] <= published
        assert got[-1].pose.position.x == float(stamps[-1])  # the bytes arrived intact
        big.publish(UInt8MultiArray(data=bytes(5000)))  # more than one datagram carries
        assert spin_until(executor, lambda: a.counters['drop_ts_too_large'] == 1)
        _, sent = a.transport.stats()
        _, received = b.transport.stats()
        assert sent['ts_sent'] >= len(got) and sent.get('ts_sent_bytes', 0) > 0
        assert sent['datagrams_sent'] >= sent['ts_sent']
        assert a.transport.engine.links['tsbravo'].sender.sent_datagrams == 0  # no ARQ
        assert received.get('drop_ts_replayed', 0) == 0
        assert b.counters['ts_published'] >= len(got)  # (the probe may not have read all yet)
    finally:
        _close(executor, nodes)


def test_a_middle_bridge_relays_samples_hop_by_hop(ctx, key_file):
    topics = [('pose', POSE, None)]
    a = _bridge(ctx, '/mmt_tsr_a', 'tralpha', [('trbravo', NOBODY)], key_file,
                topics=[('pose', POSE, ['trcharlie'])], via=('trcharlie', 'trbravo'))
    b = _bridge(ctx, '/mmt_tsr_b', 'trbravo', [('tralpha', _port_of(a)), ('trcharlie', NOBODY)],
                key_file, topics=topics)
    c = _bridge(ctx, '/mmt_tsr_c', 'trcharlie', [('trbravo', _port_of(b))], key_file,
                topics=topics, via=('tralpha', 'trbravo'))
    probe = rclpy.create_node('mmt_tsr_probe', context=ctx)
    nodes = (a, b, c, probe)
    executor = _run(nodes, ctx)
    got: list[PoseStamped] = []
    probe.create_subscription(PoseStamped, '/mmt_tsr_c/tralpha/pose', got.append,
                              qos.TIME_SENSITIVE)
    pub = probe.create_publisher(PoseStamped, '/mmt_tsr_a/pose', qos.TIME_SENSITIVE)
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0)
        _publish_until(executor, pub, _pose, lambda: len(got) >= 10)
        stamps = [m.header.stamp.sec for m in got]
        assert stamps == sorted(set(stamps))
        assert b.counters['ts_relayed'] >= len(got)
        assert b.counters['ts_published'] == 0  # not for the middle bridge
    finally:
        _close(executor, nodes)


def test_an_unknown_time_sensitive_type_stops_the_node_naming_the_parameter(ctx, key_file):
    with pytest.raises(ParameterError, match=r"'topics\.pose\.type' = 'nopkg_xyz/msg/Pose'"):
        _bridge(ctx, '/mmt_tsbad', 'tsbad', [('tsother', NOBODY)], key_file,
                topics=[('pose', 'nopkg_xyz/msg/Pose', ['tsother'])])


@pytest.mark.parametrize('name, extra, message', [
    # Read: the subscription raised InvalidTopicNameException / ValueError at start-up.
    ('pose', {'topics.pose.local_topic': 'pose/'}, r"'topics\.pose\.local_topic' = 'pose/'"),
    ('pose', {'topics.pose.local_topic': 'a//b'}, r"'topics\.pose\.local_topic' = 'a//b'"),
    ('pose', {'topics.pose.local_topic': '{x}'}, r"'topics\.pose\.local_topic' = '\{x\}'"),
    # Republished as tsname/a/1b: the publisher, made at the first arrival, raised in the
    # executor; the topic name is refused before.
    ('a/1b', {}, r"'topic_names' = \['a/1b'\] has 'a/1b'"),
    ('a/1b', {'topics.a/1b.local_topic': 'pose'}, r"'topic_names' = \['a/1b'\] has 'a/1b'"),
    ('pose', {'topics.pose.remote_topic': '{source}/{topic}~'},
     r"'topics\.pose\.remote_topic' = '\{source\}/\{topic\}~' does not give a valid"),
])
def test_a_topic_name_ros_refuses_stops_the_node_naming_the_parameter(
        ctx, key_file, name, extra, message):
    values = {'robot_id': 'tsname', 'bind_host': '127.0.0.1', 'bind_port': 0,
              'key_file': str(key_file), 'announce_period_s': 0.1,
              'peer_ids': ['tsother'], 'peers.tsother.host': '127.0.0.1',
              'peers.tsother.port': NOBODY, 'topic_names': [name],
              f'topics.{name}.data_class': 'time-sensitive', f'topics.{name}.type': POSE,
              f'topics.{name}.rate_bytes_per_s': 50_000.0,
              f'topics.{name}.destinations': ['tsother'], **extra}
    with pytest.raises(ParameterError, match=message):
        BridgeNode(context=ctx, namespace='/mmt_tsname', parameter_overrides=[
            Parameter(k, value=v) for k, v in values.items()])
