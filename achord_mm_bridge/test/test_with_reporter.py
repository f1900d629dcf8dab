"""Contract check: two Data Reporters talk through two bridges over 127.0.0.1, end to end."""

from achord_common import qos, testing
from achord_common.testing import fresh_context
from achord_data_reporter.node import DataReporterNode
from achord_mm_bridge.node import BridgeNode
from achord_msgs.msg import BufferStatus
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import String

DEADLINE_S = 60.0
COUNT = 40


def _p(**values):
    return [Parameter(k.replace('__', '.'), value=v) for k, v in values.items()]


@pytest.fixture
def ctx():
    with fresh_context() as context:
        yield context


def test_reporter_to_reporter_through_two_bridges(ctx, tmp_path):
    key = tmp_path / 'key'
    key.write_text('c3' * 32)
    ns_s, ns_b = '/mmt_e2e_spot1', '/mmt_e2e_base'
    # Each bridge binds any free port; spot1 learns base's from its announcement (until
    # then it has 9, where nobody listens).
    bridge_params = dict(bind_host='127.0.0.1', bind_port=0, key_file=str(key),
                         announce_period_s=0.1, status_period_s=0.2)
    spot1 = BridgeNode(context=ctx, namespace=ns_s, parameter_overrides=_p(
        robot_id='spot1', peer_ids=['base'], peers__base__host='127.0.0.1', peers__base__port=9,
        **bridge_params))
    nodes = [
        spot1,
        BridgeNode(context=ctx, namespace=ns_b, parameter_overrides=_p(
            robot_id='base', peer_ids=['spot1'], peers__spot1__host='127.0.0.1',
            peers__spot1__port=spot1.transport.address[1], **bridge_params)),
        DataReporterNode(context=ctx, namespace=ns_s, parameter_overrides=_p(
            robot_id='spot1', store_dir='', topic_names=['chatter'],
            topics__chatter__type='std_msgs/msg/String', topics__chatter__data_class='key',
            topics__chatter__destinations=['base'], status_period_s=0.2,
            key_file=str(key))),
        DataReporterNode(context=ctx, namespace=ns_b, parameter_overrides=_p(
            robot_id='base', store_dir='', status_period_s=0.2, key_file=str(key))),
    ]
    probe = rclpy.create_node('mmt_e2e_probe', context=ctx)
    nodes.append(probe)
    executor = SingleThreadedExecutor(context=ctx)
    for node in nodes:
        executor.add_node(node)
    got, status = [], []
    probe.create_subscription(String, ns_b + '/spot1/chatter', lambda m: got.append(m.data),
                              qos.KEY)
    probe.create_subscription(BufferStatus, ns_s + '/buffer_status', status.append, qos.STATUS)
    pub = probe.create_publisher(String, ns_s + '/chatter', qos.KEY)

    def spin_until(done):
        return testing.spin_until(executor, done, DEADLINE_S, step_s=0.02)

    try:
        assert spin_until(lambda: pub.get_subscription_count() > 0)
        for i in range(COUNT):
            pub.publish(String(data=f'hello {i} ' + 'x' * 2000))
        assert spin_until(lambda: len(got) >= COUNT), f'only {len(got)} arrived'
        assert got == [f'hello {i} ' + 'x' * 2000 for i in range(COUNT)]  # key: in order
        # End-to-end Acks came back through the bridges: the sender's queue empties.
        status.clear()
        assert spin_until(lambda: status and status[-1].total_messages == 0)
        assert len(got) == COUNT
        assert nodes[0].counters['sent_envelope'] >= COUNT
        assert nodes[1].counters['sent_ack'] >= 1
        assert nodes[0].counters['received_ack'] >= 1
        # Its bridge's link_status is authentic: taken (its message limit known), none refused.
        reporter = nodes[2].core
        assert spin_until(lambda: reporter._transport_limit == nodes[0].carries_up_to_bytes)
        assert not [name for name in reporter.counters
                    if name.startswith('link_status_rejected')]
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
