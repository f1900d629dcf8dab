"""An Envelope crosses two processes over Fast DDS and comes back intact."""

import os
import pathlib
import subprocess
import sys
import time

from achord_common import qos
from achord_msgs.msg import Envelope
import rclpy

HERE = pathlib.Path(__file__).parent


def test_envelope_round_trip_between_two_processes():
    child = subprocess.Popen(
        [sys.executable, str(HERE / 'envelope_echo.py'), '--ros-args',
         '-r', '__ns:=/echo_side', '-r', 'ping:=/roundtrip/ping', '-r', 'pong:=/roundtrip/pong'],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('prober', namespace='/roundtrip', context=context)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(node)
        pub = node.create_publisher(Envelope, 'ping', qos.TRANSPORT)
        got = []
        node.create_subscription(Envelope, 'pong', got.append, qos.TRANSPORT)
        payload = bytes(range(256)) * 40
        sent = Envelope(source='base', destination='spot1', topic='artifacts',
                        type_name='std_msgs/msg/String', seq=41,
                        data_class=Envelope.DATA_CLASS_KEY, codec=Envelope.CODEC_NONE,
                        raw_size=len(payload), payload=payload)
        deadline = time.monotonic() + 30.0
        next_send = 0.0
        while not got and time.monotonic() < deadline and child.poll() is None:
            if time.monotonic() >= next_send:  # resend until the echo has discovered us
                pub.publish(sent)
                next_send = time.monotonic() + 0.5
            executor.spin_once(timeout_sec=0.1)
        assert got, 'no Envelope came back within 30 s; child said:\n' + _stop(child)
        back = got[0]
        assert (back.seq, back.source, back.destination) == (42, 'spot1', 'base')
        assert bytes(back.payload) == payload
        assert back.topic == 'artifacts' and back.data_class == Envelope.DATA_CLASS_KEY
    finally:
        context.try_shutdown()
        _stop(child)


def _stop(child: subprocess.Popen) -> str:
    if child.poll() is None:
        child.terminate()
    try:
        out, _ = child.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        child.kill()
        out, _ = child.communicate()
    return out or ''
