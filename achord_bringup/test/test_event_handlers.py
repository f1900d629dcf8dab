"""A bring-up drops rclpy's default QoS-event handlers; its endpoints keep working."""

from achord_common.entrypoint import drop_default_event_handlers
from achord_common.testing import fresh_context, spin_until
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String


def test_default_handlers_go_own_handlers_stay_and_messages_still_flow():
    with fresh_context(['--ros-args', '-r', '__ns:=/event_handlers_test']) as context:
        node = Node('probe', context=context)
        got = []
        pub = node.create_publisher(String, 'chatter', 10)
        node.create_subscription(String, 'chatter', got.append, 10)
        own = SubscriptionEventCallbacks(matched=lambda event: None)
        node.create_subscription(String, 'chatter', lambda msg: None, 10, event_callbacks=own)
        before = len(list(node.waitables))
        dropped = drop_default_event_handlers(node)
        # Two per endpoint (incompatible QoS, incompatible type); the `matched` handler stays.
        # Each node also owns a /rosout publisher and a parameter_events publisher.
        assert dropped >= 6
        assert len(list(node.waitables)) == before - dropped
        assert any(getattr(w, 'callback', None) is own.matched for w in node.waitables)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        assert spin_until(executor, lambda: bool(pub.publish(String(data='x'))) or bool(got))
        node.destroy_publisher(pub)  # must not trip over the handlers that were dropped
        executor.shutdown()
        node.destroy_node()
