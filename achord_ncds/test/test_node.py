"""The ncds_driver node with real rclpy and the simulated dispenser on a real pty."""

import os

from achord_data_reporter.param_spec import ParameterError
from achord_data_reporter.qos import KEY, MISSION_CRITICAL, STATUS, TIME_SENSITIVE
from achord_data_reporter.testing import fresh_context, spin_until
from achord_msgs.msg import (BottleneckSnr, BottleneckSnrArray, DropIntent, MeshNodeState,
                             NcdsStatus)
from achord_ncds.convert import stamp
from achord_ncds.node import main, NcdsDriverNode
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

DEADLINE_S = 10.0
FAST = ('intent_hold_s:=0.2', 'status_period_s:=0.1')


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


class Harness:
    """The node under test plus a probe node standing in for the robot and its peers."""

    def __init__(self, ctx, name, params=()):
        self.namespace = f'/ncds_test_{os.getpid()}_{name}'
        args = ['--ros-args', '-r', f'__ns:={self.namespace}']
        for param in FAST + tuple(params):
            args += ['-p', param]
        self.node = NcdsDriverNode(context=ctx, cli_args=args)
        self.probe = Node('probe', namespace=self.namespace, context=ctx)
        self.claims, self.status, self.diagnostics, self.radios = [], [], [], []
        self.probe.create_subscription(MeshNodeState, 'mesh/nodes', self.radios.append, KEY)
        self.probe.create_subscription(DropIntent, 'ncds/drop_claims', self.claims.append,
                                       MISSION_CRITICAL)
        self.probe.create_subscription(NcdsStatus, 'ncds/status', self.status.append, STATUS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, STATUS)
        self.pose_pub = self.probe.create_publisher(PoseStamped, 'pose', TIME_SENSITIVE)
        self.snr_pub = self.probe.create_publisher(BottleneckSnrArray, 'comms/bottleneck_snr',
                                                   STATUS)
        self.claim_pub = self.probe.create_publisher(DropIntent, 'ncds/drop_claims',
                                                     MISSION_CRITICAL)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)

    def _on_diag(self, msg):
        self.diagnostics += [s for s in msg.status if s.hardware_id == self.namespace]

    def sample(self, x, snr_db, *, robot='spot1', frame_id='map'):
        """Publish the robot's pose, then the comms model's bottleneck array."""
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        pose.pose.position.x = x
        self.pose_pub.publish(pose)
        self.spin_until(lambda: False, 0.02)
        self.snr_pub.publish(BottleneckSnrArray(robots=[
            BottleneckSnr(node_id='spot9', snr_db=30.0),
            BottleneckSnr(node_id=robot, snr_db=snr_db)]))

    def own_claims(self, kind):
        return [c for c in self.claims if c.robot == 'spot1' and c.kind == kind]

    def diag_value(self, key):
        if not self.diagnostics:
            return None
        return {kv.key: kv.value for kv in self.diagnostics[-1].values}.get(key)

    def spin_until(self, predicate, deadline_s=DEADLINE_S):
        return spin_until(self.executor, predicate, deadline_s)

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def harness_factory(context):
    made = []

    def make(name, params=()):
        made.append(Harness(context, name, params))
        return made[-1]
    yield make
    for harness in made:
        harness.close()


def test_weak_link_leads_to_intent_drop_and_dropped_claim(harness_factory):
    h = harness_factory('drop')

    def dropped():
        h.sample(50.0, 15.0)
        return bool(h.own_claims(DropIntent.KIND_DROPPED))
    assert h.spin_until(dropped)
    intent = h.own_claims(DropIntent.KIND_INTENT)[0]
    done = h.own_claims(DropIntent.KIND_DROPPED)[0]
    assert (intent.position.x, intent.slot) == (50.0, DropIntent.SLOT_NONE)
    assert (done.position.x, done.slot, done.header.frame_id) == (50.0, 0, 'map')
    assert h.spin_until(lambda: h.status and h.status[-1].drops == 1)
    status = h.status[-1]
    assert list(status.slots) == [NcdsStatus.SLOT_USED] + [NcdsStatus.SLOT_LOADED] * 5
    assert status.remaining == 5 and status.link_up and status.phase == 'idle'
    assert h.node.simulated_dispenser.device.counters['drops'] == 1
    assert h.spin_until(lambda: bool(h.radios))
    radio = h.radios[-1]
    assert (radio.id, radio.kind, radio.position.x, radio.removed) == (
        'spot1/radio0', MeshNodeState.KIND_RADIO, 50.0, False)


def test_jamming_dispenser_is_retried_then_exhausted(harness_factory):
    h = harness_factory('jam', ['sim.jam_probability:=1.0'])

    def exhausted():
        h.sample(50.0, 15.0)
        return bool(h.status) and h.status[-1].phase == 'exhausted'
    assert h.spin_until(exhausted)
    status = h.status[-1]
    assert list(status.slots) == [NcdsStatus.SLOT_JAMMED] * 6
    # Two attempts per slot; under heavy load a reply may come after the 2 s timeout (it is
    # then stale by its tag and the retry goes out): jams and timeouts share the 12 attempts.
    assert status.jams + status.timeouts == 12 and status.remaining == 0
    assert h.node.simulated_dispenser.device.counters['jams'] == 12
    assert h.spin_until(lambda: h.diagnostics and h.diagnostics[-1].message ==
                        'dispenser exhausted')


def test_earlier_claim_of_another_robot_nearby_blocks_the_drop(harness_factory):
    h = harness_factory('claim', ['intent_hold_s:=5.0'])
    claim = DropIntent(robot='spot2', kind=DropIntent.KIND_INTENT)
    claim.position.x = 52.0
    claim.header.stamp = stamp(h.node.get_clock().now().nanoseconds * 1e-9)
    h.claim_pub.publish(claim)
    assert h.spin_until(lambda: h.diag_value('claims') == '1')

    def blocked():
        h.sample(50.0, 15.0)
        return h.diag_value('blocked_by_claims') not in (None, '0')
    assert h.spin_until(blocked)
    assert h.own_claims(DropIntent.KIND_INTENT) == []


def test_malformed_claim_is_counted_not_fatal(harness_factory):
    h = harness_factory('bad_claim')
    h.claim_pub.publish(DropIntent(robot='spot2', kind=7))
    assert h.spin_until(lambda: h.diag_value('rejected_claims') == '1')


def test_status_sync_at_start_is_reported(harness_factory):
    h = harness_factory('sync')
    assert h.spin_until(lambda: h.diag_value('status_syncs') == '1')
    assert h.diagnostics[-1].level == b'\x00'


def test_missing_serial_device_stops_the_node_naming_the_parameter(context, tmp_path):
    path = str(tmp_path / 'ttyUSB9')
    with pytest.raises(ParameterError) as raised:
        NcdsDriverNode(context=context, cli_args=['--ros-args', '-p', f'serial_port:={path}'])
    assert f"parameter 'serial_port' = '{path}': cannot open {path}" in str(raised.value)


def test_floor_not_below_drop_threshold_names_both(context):
    with pytest.raises(ParameterError) as raised:
        NcdsDriverNode(context=context, cli_args=[
            '--ros-args', '-p', 'comms_floor_snr_db:=25.0'])
    text = str(raised.value)
    assert "'comms_floor_snr_db' = 25.0" in text and "'drop_below_snr_db' = 20.0" in text


def test_entry_point_exits_2_on_a_bad_parameter(capsys):
    assert main(['ncds_driver', '--ros-args', '-p', 'baud:=12345']) == 2
    assert "parameter 'baud' = 12345 is not one of" in capsys.readouterr().err


def test_reply_with_an_unknown_tag_is_stale_and_counted(harness_factory):
    from achord_ncds.dispenser_protocol import encode, Reply, reply
    h = harness_factory('stale')
    assert h.spin_until(lambda: h.diag_value('status_syncs') == '1')
    h.node.simulated_dispenser.inject(b'\x00\x13' + encode(reply(Reply.OK, tag=200, slot=0)))
    assert h.spin_until(lambda: h.diag_value('stale_replies') == '1')
    assert int(h.diag_value('parser_discarded_bytes')) >= 2
    assert h.status[-1].slots[0] == NcdsStatus.SLOT_LOADED


def test_entry_point_refuses_a_misspelt_parameter_file_entry(tmp_path, capsys):
    params = tmp_path / 'typo.yaml'
    params.write_text('/typo/ncds_driver:\n  ros__parameters:\n    min_spacing: 5.0\n')
    code = main(['ncds_driver', '--ros-args', '--params-file', str(params),
                 '-r', '__ns:=/typo'])
    assert code == 2
    assert "did you mean 'min_spacing_m'?" in capsys.readouterr().err


def test_bottleneck_without_this_robot_or_pose_in_another_frame_is_counted(harness_factory):
    h = harness_factory('inputs')

    def counted():
        h.sample(50.0, 15.0, robot='spot2')
        h.sample(50.0, 30.0, frame_id='odom')
        return h.diag_value('no_own_bottleneck') not in (None, '0') and \
            h.diag_value('rejected_poses') not in (None, '0')
    assert h.spin_until(counted)
    assert h.own_claims(DropIntent.KIND_INTENT) == []
