"""
Child process for test_envelope_two_processes: echo Envelopes back with seq + 1.

Run as `python envelope_echo.py --ros-args -r __ns:=/echo_side`; it answers on `pong` every
Envelope it gets on `ping`, so the test sees a message cross two processes in both directions.
"""

import sys

from achord_common import qos
from achord_common.entrypoint import run_node
from achord_msgs.msg import Envelope
from rclpy.node import Node


class EnvelopeEcho(Node):
    """Answers each Envelope on `ping` with a copy on `pong` whose seq is one higher."""

    def __init__(self) -> None:
        super().__init__('envelope_echo')
        self._pub = self.create_publisher(Envelope, 'pong', qos.TRANSPORT)
        self.create_subscription(Envelope, 'ping', self._on_ping, qos.TRANSPORT)
        self.get_logger().info('ready')

    def _on_ping(self, msg: Envelope) -> None:
        msg.seq += 1
        msg.source, msg.destination = msg.destination, msg.source
        self._pub.publish(msg)


if __name__ == '__main__':
    sys.exit(run_node(EnvelopeEcho, sys.argv))
