"""The rclpy profiles match the data classes, and endpoints built with them talk."""

from achord_common import qos
from achord_common.data_classes import DataClass
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy


def test_profiles_follow_the_data_class_table():
    assert qos.KEY.reliability == ReliabilityPolicy.RELIABLE
    assert qos.KEY.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.MISSION_CRITICAL.history == HistoryPolicy.KEEP_ALL
    assert qos.TIME_SENSITIVE.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.TIME_SENSITIVE.depth == 1
    assert qos.TIME_SENSITIVE.lifespan.nanoseconds == 500_000_000
    assert qos.STATUS.durability == DurabilityPolicy.VOLATILE


def test_override_reaches_the_rclpy_profile():
    profile = qos.profile_for(DataClass.KEY, {'depth': 3, 'reliability': 'best_effort'})
    assert profile.depth == 3
    assert profile.reliability == ReliabilityPolicy.BEST_EFFORT


def test_transient_local_key_topic_reaches_a_late_subscriber():
    """A key topic keeps its last messages for a subscriber that joins later."""
    from std_msgs.msg import String
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('qos_late_joiner', context=context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        pub = node.create_publisher(String, 'qos_test/key_topic', qos.KEY,
                                    qos_overriding_options=qos.overriding_options())
        for i in range(3):
            pub.publish(String(data=f'm{i}'))
        got = []
        node.create_subscription(String, 'qos_test/key_topic', lambda m: got.append(m.data),
                                 qos.KEY)
        deadline = node.get_clock().now().nanoseconds + 10_000_000_000
        while len(got) < 3 and node.get_clock().now().nanoseconds < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert got == ['m0', 'm1', 'm2']
    finally:
        context.try_shutdown()
