"""The return_to_comms node, real rclpy: backlog, pose and IRM in; state, proposals out."""

from achord_behaviors.node import main, ReturnToCommsNode
from achord_common.param_spec import ParameterError
from achord_common.qos import GOAL_PROPOSALS as PROPOSALS, KEY, STATUS, TIME_SENSITIVE
from achord_common.testing import fresh_context, spin_until
from achord_msgs.msg import BehaviorState, BufferStatus, GoalProposal, IrmDelta, TopicBuffer
from achord_msgs.names import behavior_state_name
from behaviors_testing import corridor
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from node_testing import delta_msg, namespace, pose_msg, publish_until
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

NAMES = {BehaviorState.STATE_EXPLORING: 'EXPLORING', BehaviorState.STATE_RETURNING: 'RETURNING',
         BehaviorState.STATE_WAITING: 'WAITING'}


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


class Harness:
    """The node under test plus a probe node that publishes its inputs and listens."""

    def __init__(self, ctx, name, params=()):
        self.namespace = namespace(f'rtc_{name}')
        args = ['--ros-args', '-r', f'__ns:={self.namespace}']
        for param in ('period_s:=0.1',) + tuple(params):
            args += ['-p', param]
        self.node = ReturnToCommsNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=self.namespace, context=ctx)
        self.messages = []
        self.proposals = []
        self.diagnostics = []
        self.probe.create_subscription(BehaviorState, 'behavior/state',
                                       self.messages.append, STATUS)
        self.probe.create_subscription(GoalProposal, 'goals/proposals', self.proposals.append,
                                       PROPOSALS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, STATUS)
        self.status_pub = self.probe.create_publisher(BufferStatus, 'buffer_status', STATUS)
        self.pose_pub = self.probe.create_publisher(PoseStamped, 'pose', TIME_SENSITIVE)
        self.delta_pub = self.probe.create_publisher(IrmDelta, 'irm/delta', KEY)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)

    @property
    def states(self):
        return [behavior_state_name(m.state) for m in self.messages]

    def _on_diag(self, msg):
        for status in msg.status:
            if status.hardware_id == self.namespace:
                self.diagnostics.append(status)

    def send_until_state(self, total_bytes, state, topics=()):
        """Publish the backlog until the node reports the expected state (bounded)."""
        return publish_until(
            self.executor,
            lambda: self.status_pub.publish(BufferStatus(robot='spot1', total_bytes=total_bytes,
                                                         topics=list(topics))),
            lambda: self.states[-1:] == [state])

    def pose_until_state(self, x, y, state):
        return publish_until(self.executor, lambda: self.pose_pub.publish(pose_msg(x, y)),
                             lambda: self.states[-1:] == [state])

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


def test_backlog_above_upper_returns_and_below_lower_resumes(context):
    harness = Harness(context, 'cycle')
    try:
        assert spin_until(harness.executor, lambda: harness.states[-1:] == ['EXPLORING'])
        assert harness.send_until_state(350_000, 'RETURNING')

        # Inside the band: the state holds (hysteresis).
        def band_sample_seen():
            harness.status_pub.publish(BufferStatus(total_bytes=250_000))
            return harness.messages[-1].backlog_bytes == 250_000
        assert spin_until(harness.executor, band_sample_seen)
        assert harness.states[-1] == 'RETURNING'
        assert harness.send_until_state(150_000, 'EXPLORING')
        last = harness.messages[-1]
        assert (last.episode, last.reason, last.has_target) == (1, 'backlog_low', False)
    finally:
        harness.close()


def test_reaches_waiting_at_the_checkpoint_of_a_published_irm_delta(context):
    harness = Harness(context, 'waiting', ['robot_id:=spot1'])
    try:
        irm = corridor()
        assert publish_until(harness.executor,
                             lambda: harness.delta_pub.publish(delta_msg(irm)),
                             lambda: harness.node._replica.irm.version > 0)
        assert harness.pose_until_state(140.0, 0.0, 'EXPLORING')
        assert harness.send_until_state(400_000, 'RETURNING')
        returning = harness.messages[-1]
        assert (returning.robot, returning.target_id, returning.target_snr_db,
                returning.reason, returning.episode) == ('spot1', 'far', 25.0, 'backlog_high', 1)
        assert returning.target_pose.position.x == 120.0
        # The goal goes to the arbiter: active, at the checkpoint.
        assert spin_until(harness.executor, lambda: any(
            p.active and p.label == 'far' for p in harness.proposals))
        proposal = [p for p in harness.proposals if p.active][-1]
        assert proposal.source == GoalProposal.SOURCE_RETURN_TO_COMMS
        assert (proposal.pose.position.x, proposal.header.frame_id) == (120.0, 'map')
        # The robot drives there.
        assert harness.pose_until_state(121.0, 1.0, 'WAITING')
        waiting = harness.messages[-1]
        assert (waiting.target_id, waiting.reason, waiting.has_target) == ('far', 'arrived', True)
        # Still proposed while waiting; one withdrawal when the backlog drains.
        count = len(harness.proposals)
        assert spin_until(harness.executor, lambda: len(harness.proposals) > count + 1)
        assert all(p.active for p in harness.proposals)
        assert harness.send_until_state(100_000, 'EXPLORING')
        assert spin_until(harness.executor, lambda: not harness.proposals[-1].active)
        # Three more ticks (each publishes the state): no second withdrawal from any.
        ticks = len(harness.messages)
        assert spin_until(harness.executor, lambda: len(harness.messages) >= ticks + 3)
        assert [p.active for p in harness.proposals].count(False) == 1
    finally:
        harness.close()


def test_backlog_destinations_limit_the_backlog_to_those_queues(context):
    harness = Harness(context, 'dest', ['backlog_destinations:=[base]'])
    topics = [TopicBuffer(topic='irm_delta', destination='spot2', queued_bytes=900_000),
              TopicBuffer(topic='map', destination='base', queued_bytes=250_000)]
    try:
        # 1.15 MB in total, but only 250 kB towards the base: keeps exploring.
        assert publish_until(
            harness.executor,
            lambda: harness.status_pub.publish(BufferStatus(total_bytes=1_150_000,
                                                            topics=topics)),
            lambda: harness.messages[-1:] and harness.messages[-1].backlog_bytes == 250_000)
        assert harness.states[-1] == 'EXPLORING'
        topics[1].queued_bytes = 300_000
        assert harness.send_until_state(1_200_000, 'RETURNING', topics)
    finally:
        harness.close()


def test_thresholds_come_from_parameters(context):
    harness = Harness(context, 'params', ['upper_bytes:=1000', 'lower_bytes:=10'])
    try:
        assert harness.send_until_state(1000, 'RETURNING')
        assert harness.send_until_state(9, 'EXPLORING')
    finally:
        harness.close()


def _set_remote(harness, **values):
    # What `ros2 param set` does: the node's set_parameters service, from another node.
    client = AsyncParameterClient(harness.probe, f'{harness.namespace}/return_to_comms')
    assert spin_until(harness.executor, lambda: client.services_are_ready())
    future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    assert spin_until(harness.executor, future.done)
    return future.result().results


def _judged(harness, total_bytes):
    # The state once the node has taken this backlog (its state message carries it).
    assert publish_until(
        harness.executor, lambda: harness.status_pub.publish(BufferStatus(
            robot='spot1', total_bytes=total_bytes)),
        lambda: harness.messages and harness.messages[-1].backlog_bytes == total_bytes)
    return harness.states[-1]


def test_thresholds_change_at_run_time_through_the_parameter_service(context):
    harness = Harness(context, 'tune')
    try:
        assert spin_until(harness.executor, lambda: harness.states[-1:] == ['EXPLORING'])
        # 250 kB is under the default 300 kB: the robot keeps exploring.
        assert _judged(harness, 250_000) == 'EXPLORING'
        [result] = _set_remote(harness, upper_bytes=240_000)
        assert result.successful, result.reason
        assert harness.node.get_parameter('upper_bytes').value == 240_000
        assert harness.send_until_state(250_000, 'RETURNING')
        # Lower the band's floor while returning: the episode goes on, then ends below it.
        [result] = _set_remote(harness, lower_bytes=100_000)
        assert result.successful, result.reason
        assert _judged(harness, 150_000) == 'RETURNING'
        assert harness.messages[-1].episode == 1
        assert harness.send_until_state(90_000, 'EXPLORING')
        # Checked as at start-up: a band upside down, a value out of range, identity.
        [result] = _set_remote(harness, lower_bytes=500_000)
        assert not result.successful
        assert "'lower_bytes' = 500000 must be less than parameter 'upper_bytes'" in \
            result.reason
        [result] = _set_remote(harness, timeout_s=0.5)
        assert not result.successful
        [result] = _set_remote(harness, robot_id='spot9')
        assert not result.successful
        assert harness.node.get_parameter('lower_bytes').value == 100_000
    finally:
        harness.close()


def test_diagnostics_report_state_and_counters(context):
    harness = Harness(context, 'diag')
    try:
        assert harness.pose_until_state(50.0, 0.0, 'EXPLORING')
        assert harness.send_until_state(400_000, 'RETURNING')

        def returning_reported():
            return any(s.message == 'RETURNING' for s in harness.diagnostics)
        assert spin_until(harness.executor, returning_reported)
        status = [s for s in harness.diagnostics if s.message == 'RETURNING'][-1]
        values = {kv.key: kv.value for kv in status.values}
        # No IRM received: the base from base_position.
        assert values['state'] == 'RETURNING' and values['target'] == 'base'
        assert values['returns'] == '1' and values['backlog_bytes'] == '400000'
        assert status.level == b'\x00'
    finally:
        harness.close()


def _diag_values(harness):
    return {kv.key: kv.value for kv in harness.diagnostics[-1].values} \
        if harness.diagnostics else {}


def test_a_pose_in_another_frame_is_rejected_and_counted(context):
    # Poses are map-frame positions (README): one in 'odom' was used as if it were one.
    harness = Harness(context, 'odom')
    try:
        odom = pose_msg(5.0, 5.0)
        odom.header.frame_id = 'odom'
        assert publish_until(harness.executor, lambda: harness.pose_pub.publish(odom),
                             lambda: int(_diag_values(harness).get('rejected_pose', 0)) > 0)
        assert _diag_values(harness)['pose_samples'] == '0'
        unframed = pose_msg(5.0, 5.0)
        unframed.header.frame_id = ''
        assert publish_until(harness.executor, lambda: harness.pose_pub.publish(unframed),
                             lambda: int(_diag_values(harness).get('pose_samples', 0)) > 0)
    finally:
        harness.close()


def test_diagnostics_warn_when_returning_without_a_pose(context):
    harness = Harness(context, 'nopose')
    try:
        assert harness.send_until_state(400_000, 'RETURNING')
        assert spin_until(harness.executor, lambda: any(
            s.message == 'returning without any pose received' and s.level == b'\x01'
            for s in harness.diagnostics))
    finally:
        harness.close()


def test_diagnostics_warn_before_any_buffer_status(context):
    harness = Harness(context, 'nodata')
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


def test_without_robot_id_or_namespace_the_node_refuses_to_start(context):
    with pytest.raises(ParameterError, match="parameter 'robot_id' is empty"):
        ReturnToCommsNode(context=context, cli_args=['--ros-args'])


def test_entry_point_exits_2_on_a_bad_parameter(capsys):
    code = main(['return_to_comms', '--ros-args', '-p', 'timeout_s:=0.5'])
    assert code == 2
    assert "parameter 'timeout_s' = 0.5 is out of range 1..3600" in capsys.readouterr().err


def test_diagnostics_warn_when_buffer_status_goes_stale(context):
    harness = Harness(context, 'stale', ['stale_after_s:=0.2'])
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


def test_every_core_state_has_its_message_constant_of_the_same_name():
    from achord_behaviors.convert import STATE_TO_MSG
    from achord_behaviors.return_to_comms import BehaviorState as State
    assert {s: behavior_state_name(STATE_TO_MSG[s]) for s in State} == {s: s.value for s in State}
