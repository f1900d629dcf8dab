"""The return_to_comms node, real rclpy: BufferStatus in, behavior/state and diagnostics out."""

import os
import time

from achord_behaviors.node import main, ReturnToCommsNode
from achord_data_reporter.param_spec import ParameterError
from achord_data_reporter.qos import STATUS
from achord_data_reporter.testing import fresh_context, spin_until
from achord_msgs.msg import BufferStatus
from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

DEADLINE_S = 10.0


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


def _namespace(name):
    return f'/rtc_test_{os.getpid()}_{name}'


class Harness:
    """The node under test plus a probe node that publishes BufferStatus and listens."""

    def __init__(self, ctx, namespace, params=()):
        args = ['--ros-args', '-r', f'__ns:={namespace}']
        for param in ('period_s:=0.1',) + tuple(params):
            args += ['-p', param]
        self.node = ReturnToCommsNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=namespace, context=ctx)
        self.states = []
        self.diagnostics = []
        self.probe.create_subscription(String, 'behavior/state',
                                       lambda m: self.states.append(m.data), STATUS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, STATUS)
        self.pub = self.probe.create_publisher(BufferStatus, 'buffer_status', STATUS)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        self.namespace = namespace

    def _on_diag(self, msg):
        for status in msg.status:
            if status.hardware_id == self.namespace:
                self.diagnostics.append(status)

    def send_until_state(self, total_bytes, state):
        """Publish the backlog until the node reports the expected state (bounded)."""
        end = time.monotonic() + DEADLINE_S
        while time.monotonic() < end:
            self.pub.publish(BufferStatus(robot='spot1', total_bytes=total_bytes))
            if spin_until(self.executor, lambda: self.states[-1:] == [state], 0.3):
                return True
        return False

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


def test_backlog_above_upper_returns_and_below_lower_resumes(context):
    harness = Harness(context, _namespace('cycle'))
    try:
        assert spin_until(harness.executor, lambda: harness.states[-1:] == ['EXPLORING'])
        assert harness.send_until_state(350_000, 'RETURNING')

        # Inside the band: the state holds (hysteresis).
        def band_sample_seen():
            harness.pub.publish(BufferStatus(total_bytes=250_000))
            return any(v.key == 'backlog_bytes' and v.value == '250000'
                       for s in harness.diagnostics[-1:] for v in s.values)
        assert spin_until(harness.executor, band_sample_seen)
        assert harness.diagnostics[-1].message == 'RETURNING'
        assert harness.states[-1] == 'RETURNING'
        assert harness.send_until_state(150_000, 'EXPLORING')
    finally:
        harness.close()


def test_thresholds_come_from_parameters(context):
    harness = Harness(context, _namespace('params'),
                      ['upper_bytes:=1000', 'lower_bytes:=10'])
    try:
        assert harness.send_until_state(1000, 'RETURNING')
        assert harness.send_until_state(9, 'EXPLORING')
    finally:
        harness.close()


def test_diagnostics_report_state_and_counters(context):
    harness = Harness(context, _namespace('diag'))
    try:
        assert harness.send_until_state(400_000, 'RETURNING')

        def returning_reported():
            return any(s.message == 'RETURNING' for s in harness.diagnostics)
        assert spin_until(harness.executor, returning_reported)
        status = [s for s in harness.diagnostics if s.message == 'RETURNING'][-1]
        values = {kv.key: kv.value for kv in status.values}
        assert values['state'] == 'RETURNING' and values['target'] == 'base'
        assert values['returns'] == '1' and values['backlog_bytes'] == '400000'
        assert status.level == b'\x00'
    finally:
        harness.close()


def test_diagnostics_warn_before_any_buffer_status(context):
    harness = Harness(context, _namespace('nodata'))
    try:
        assert spin_until(harness.executor, lambda: bool(harness.diagnostics))
        assert harness.diagnostics[0].level == b'\x01'
        assert harness.diagnostics[0].message == 'no buffer_status received yet'
    finally:
        harness.close()


def test_lower_not_below_upper_stops_the_node_naming_both(context):
    with pytest.raises(ParameterError) as raised:
        ReturnToCommsNode(context=context, cli_args=[
            '--ros-args', '-p', 'upper_bytes:=1000', '-p', 'lower_bytes:=1000'])
    assert "'lower_bytes' = 1000" in str(raised.value)
    assert "'upper_bytes' = 1000" in str(raised.value)


def test_entry_point_exits_2_on_a_bad_parameter(capsys):
    code = main(['return_to_comms', '--ros-args', '-p', 'timeout_s:=0.5'])
    assert code == 2
    assert "parameter 'timeout_s' = 0.5 is out of range 1..3600" in capsys.readouterr().err


def test_diagnostics_warn_when_buffer_status_goes_stale(context):
    harness = Harness(context, _namespace('stale'), ['stale_after_s:=0.2'])
    try:
        assert harness.send_until_state(1, 'EXPLORING')

        def stale_reported():
            return any(s.message.startswith('buffer_status is ') and s.level == b'\x01'
                       for s in harness.diagnostics)
        assert spin_until(harness.executor, stale_reported)
    finally:
        harness.close()


def test_entry_point_refuses_a_misspelt_parameter_file_entry(tmp_path, capsys):
    params = tmp_path / 'typo.yaml'
    params.write_text('/typo/return_to_comms:\n  ros__parameters:\n    upper_byte: 5\n')
    code = main(['return_to_comms', '--ros-args', '--params-file', str(params),
                 '-r', '__ns:=/typo'])
    assert code == 2
    assert "did you mean 'upper_bytes'?" in capsys.readouterr().err
