"""The ncds_driver node with real rclpy and the simulated dispenser on a real pty."""

import math
import os
import random
import select
import threading
import time

from achord_common.param_spec import ParameterError
from achord_common.qos import KEY, MISSION_CRITICAL, STATUS, TIME_SENSITIVE
from achord_comms_model.comms_class import CommsThresholds
from achord_comms_model.convert import delta_to_msg
from achord_comms_model.irm import IrmNodeType
from builtin_interfaces.msg import Time
from achord_common.testing import fresh_context, spin_until
from achord_msgs.msg import (BottleneckSnr, BottleneckSnrArray, DropIntent, GoalProposal,
                             IrmDelta, IrmNode, MeshNodeState, NcdsStatus)
from achord_ncds.dispenser_protocol import Command, encode, FrameParser
from achord_ncds.node import main, NcdsDriverNode
from achord_ncds.pty_dispenser import PtyDispenser
from achord_ncds.simulated_dispenser import SimulatedDispenser
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from irm_trail import add_trail, irm_of
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rosgraph_msgs.msg import Clock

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
        self.goals = []
        self.probe.create_subscription(GoalProposal, 'goals/proposals', self.goals.append, 10)
        self.probe.create_subscription(MeshNodeState, 'mesh/nodes', self.radios.append, KEY)
        self.probe.create_subscription(DropIntent, 'ncds/drop_claims', self.claims.append,
                                       MISSION_CRITICAL)
        self.probe.create_subscription(NcdsStatus, 'ncds/status', self.status.append, STATUS)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, STATUS)
        self.pose_pub = self.probe.create_publisher(PoseStamped, 'pose', TIME_SENSITIVE)
        self.snr_pub = self.probe.create_publisher(BottleneckSnrArray, 'comms/bottleneck_snr',
                                                   STATUS)
        self.irm_pub = self.probe.create_publisher(IrmDelta, 'irm/delta', KEY)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)

    def _on_diag(self, msg):
        self.diagnostics += [s for s in msg.status if s.hardware_id == self.namespace]

    def pose(self, x, *, frame_id='map'):
        """Publish the robot's pose."""
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        pose.pose.position.x = x
        self.pose_pub.publish(pose)

    def sample(self, x, snr_db, *, robot='spot1', frame_id='map'):
        """Publish the robot's pose, then the comms model's bottleneck array."""
        self.pose(x, frame_id=frame_id)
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
    assert h.goals[0].active and h.goals[0].label == 'hold'
    assert h.spin_until(lambda: not h.goals[-1].active)
    assert (done.position.x, done.slot, done.header.frame_id) == (50.0, 0, 'map')
    assert h.spin_until(lambda: h.status and h.status[-1].drops == 1)
    status = h.status[-1]
    assert list(status.slots) == [NcdsStatus.SLOT_USED] + [NcdsStatus.SLOT_LOADED] * 5
    assert status.remaining == 5 and status.link_up and status.phase == NcdsStatus.PHASE_IDLE
    assert h.node.simulated_dispenser.device.counters['drops'] == 1
    assert h.spin_until(lambda: bool(h.radios))
    radio = h.radios[-1]
    assert (radio.id, radio.kind, radio.position.x, radio.removed) == (
        'spot1/radio0', MeshNodeState.KIND_RADIO, 50.0, False)


def test_drop_bound_changes_at_run_time_through_the_parameter_service(harness_factory):
    # 25 dB is above the default bound (23 dB): no drop; raised to 28 dB, the same sample
    # drops. A bound at the strong threshold is refused with the start-up message.
    h = harness_factory('tune')
    client = AsyncParameterClient(h.probe, f'{h.namespace}/ncds_driver')
    assert h.spin_until(client.services_are_ready)

    def set_remote(**values):
        future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
        assert h.spin_until(future.done)
        return future.result().results[0]

    def seen(count):
        h.sample(50.0, 25.0)
        return h.diag_value('bottleneck_samples') is not None and \
            int(h.diag_value('bottleneck_samples')) >= count
    assert h.spin_until(lambda: seen(3))
    assert not h.own_claims(DropIntent.KIND_INTENT)
    result = set_remote(drop_below_snr_db=20.0)
    assert not result.successful
    assert "'drop_below_snr_db' = 20.0 must be above parameter 'comms.strong_snr_db'" in \
        result.reason
    result = set_remote(drop_below_snr_db=28.0)
    assert result.successful, result.reason
    assert h.node.get_parameter('drop_below_snr_db').value == 28.0

    def announced():
        h.sample(50.0, 25.0)
        return bool(h.own_claims(DropIntent.KIND_INTENT))
    assert h.spin_until(announced)
    assert not set_remote(slots=3).successful  # read-only


def test_jamming_dispenser_is_retried_then_exhausted(harness_factory):
    h = harness_factory('jam', ['sim.jam_probability:=1.0'])

    def exhausted():
        h.sample(50.0, 15.0)
        return bool(h.status) and h.status[-1].phase == NcdsStatus.PHASE_EXHAUSTED
    assert h.spin_until(exhausted)
    status = h.status[-1]
    assert list(status.slots) == [NcdsStatus.SLOT_JAMMED] * 6
    # Two attempts per slot; under heavy load a reply may come after the 2 s timeout (it is
    # then stale by its tag and the retry goes out): jams and timeouts share the 12 attempts.
    assert status.jams + status.timeouts == 12 and status.remaining == 0
    assert h.node.simulated_dispenser.device.counters['jams'] == 12
    assert status.empty
    assert h.spin_until(lambda: h.diagnostics and h.diagnostics[-1].message ==
                        'dispenser empty: exploring without drops')
    assert h.diagnostics[-1].level == b'\x01'
    assert h.goals == [] or not h.goals[-1].active


def test_serial_line_lost_during_the_hold_withdraws_and_keeps_every_slot(harness_factory):
    h = harness_factory('line_down', ['intent_hold_s:=1.0'])
    assert h.spin_until(lambda: h.diag_value('status_syncs') == '1')

    def announced():
        h.sample(50.0, 15.0)
        return bool(h.own_claims(DropIntent.KIND_INTENT))
    assert h.spin_until(announced)
    h.node.simulated_dispenser.stop()  # the pty closes: the DROP cannot be written
    assert h.spin_until(lambda: bool(h.own_claims(DropIntent.KIND_WITHDRAWN)))

    def no_decision_while_down():
        h.sample(50.0, 15.0)
        return h.diag_value('link_down_samples') not in (None, '0', '1', '2')
    assert h.spin_until(no_decision_while_down)
    assert h.spin_until(lambda: h.status and not h.status[-1].link_up)
    status = h.status[-1]
    assert list(status.slots) == [NcdsStatus.SLOT_LOADED] * 6 and status.remaining == 6
    assert status.timeouts == 0 and not status.empty
    assert len(h.own_claims(DropIntent.KIND_INTENT)) == 1
    assert h.own_claims(DropIntent.KIND_DROPPED) == []
    assert h.diag_value('drops_not_sent') == '1'


class SlowFirstDrop(PtyDispenser):
    """The simulated dispenser, answering its first DROP only after 1 s."""

    def _run(self):
        parser, delayed = FrameParser(), False
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            for frame in parser.feed(os.read(self._master, 4096)):
                out = encode(self.device.handle(frame))
                if frame.code is Command.DROP and not delayed:
                    delayed = True
                    timer = threading.Timer(1.0, self._late, (out,))
                    timer.daemon = True
                    timer.start()
                else:
                    os.write(self._master, out)

    def _late(self, out):
        os.write(self._master, out)
        self.late_reply_sent.set()


def test_drop_answered_after_its_timeout_is_announced_all_the_same(harness_factory):
    device = SlowFirstDrop(SimulatedDispenser(rng=random.Random(0)))
    device.late_reply_sent = threading.Event()
    device.start()
    try:
        h = harness_factory('late', [f'serial_port:={device.path}', 'reply_timeout_s:=0.3'])

        def dropped():
            h.sample(50.0, 15.0)
            return bool(h.own_claims(DropIntent.KIND_DROPPED))
        assert h.spin_until(dropped)
        assert h.spin_until(device.late_reply_sent.is_set)
        drops = device.device.counters['drops']
        # Every radio the dispenser let fall is announced, the late one too.
        assert h.spin_until(lambda: len(h.radios) == drops and len(
            h.own_claims(DropIntent.KIND_DROPPED)) == drops)
        assert {r.id for r in h.radios} == {f'spot1/radio{slot}' for slot in range(drops)}
        assert h.spin_until(lambda: h.status and h.status[-1].drops == drops)
        assert NcdsStatus.SLOT_EMPTY not in h.status[-1].slots[:drops]
    finally:
        device.stop()


def test_sim_time_leaping_ahead_during_the_hold_does_not_cut_it_short(harness_factory):
    # Under use_sim_time, /clock leaps an hour while the robot holds for its drop: the hold
    # takes the leap as max_clock_step_s (1 s), then lasts its other 2 s of sim time.
    h = harness_factory('leap', ['use_sim_time:=true', 'intent_hold_s:=3.0'])
    clock_pub = h.probe.create_publisher(Clock, '/clock', 10)
    sim_s = [100.0]

    def publish_clock():
        clock_pub.publish(Clock(clock=Time(sec=int(sim_s[0]),
                                           nanosec=round(sim_s[0] % 1 * 1e9))))

    def clock_at(seconds):
        publish_clock()
        return h.node.get_clock().now().nanoseconds >= seconds * 1e9
    assert h.spin_until(lambda: clock_at(100.0))

    def announced():
        h.sample(50.0, 15.0)
        return bool(h.own_claims(DropIntent.KIND_INTENT))
    assert h.spin_until(announced)
    sim_s[0] += 3600.0
    published = len(h.diagnostics)

    def advance(step_s):
        sim_s[0] += step_s
        publish_clock()
    # Sim time in steps of 10 ms, one per spin, until two /diagnostics (every 0.1 s of sim
    # time) came after the leap: ticks have run since, far less than the hold's 2 s rest.
    assert h.spin_until(lambda: advance(0.01) or len(h.diagnostics) >= published + 2)
    assert (h.diag_value('phase'), h.diag_value('clock_jumps')) == ('announced', '1')
    assert h.node.simulated_dispenser.device.counters['drops'] == 0
    # Then at the pace of real time (the serial reader runs on it) until the drop is done.
    start_s, started = sim_s[0], time.monotonic()

    def real_time():
        sim_s[0] = start_s + time.monotonic() - started
        publish_clock()
    assert h.spin_until(lambda: real_time() or h.diag_value('phase') == 'idle')
    assert (h.diag_value('drops'), h.diag_value('timeouts')) == ('1', '0')
    assert len(h.own_claims(DropIntent.KIND_DROPPED)) == 1


class Echoing(PtyDispenser):
    """A half-duplex line: the driver's own bytes come back ahead of the device's reply."""

    def _run(self):
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if ready:
                data = os.read(self._master, 4096)
                os.write(self._master, data + self.device.feed(data))


def test_requests_echoed_by_the_line_are_not_taken_for_replies(harness_factory):
    device = Echoing(SimulatedDispenser(rng=random.Random(0)))
    device.start()
    try:
        h = harness_factory('echo', [f'serial_port:={device.path}'])

        def dropped():
            h.sample(50.0, 15.0)
            return bool(h.own_claims(DropIntent.KIND_DROPPED)) or bool(
                h.status and h.status[-1].empty)
        assert h.spin_until(dropped)
        assert len(h.own_claims(DropIntent.KIND_DROPPED)) == 1
        assert h.spin_until(lambda: h.status and h.status[-1].drops == 1)
        assert device.device.counters['drops'] == 1
        assert h.status[-1].slots[0] == NcdsStatus.SLOT_USED and h.status[-1].remaining == 5
        assert h.spin_until(lambda: h.diag_value('echoed_requests') not in (None, '0'))
    finally:
        device.stop()


def delta_of(irm, origin):
    """Return a whole IRM as the IrmDelta message the robot's IRM server would publish."""
    msg = delta_to_msg(irm.delta_since(0), CommsThresholds(), Time(), 'map')
    msg.origin = origin
    return msg


def test_teammate_intent_in_the_irm_makes_the_robot_skip_the_drop(harness_factory):
    h = harness_factory('teammate')
    # spot2's clock runs 1000 s ahead of this robot's: its stamps must not matter.
    now_ns = h.node.get_clock().now().nanoseconds + 1000 * 10**9
    spot2 = irm_of('spot2', now_ns=now_ns)
    spot2.upsert_node('spot2/intent', IrmNodeType.RADIO_DEPLOYMENT_INTENT, (55.0, 0.0, 0.0),
                      label='spot2')
    h.irm_pub.publish(delta_of(spot2, 'spot2'))
    assert h.spin_until(lambda: h.diag_value('intents_seen') == '1')

    def skipped():
        h.sample(50.0, 15.0)
        return bool(h.status) and h.status[-1].skipped_for_teammate >= 1
    assert h.spin_until(skipped)
    # Five more decisions taken (counted), then a status published after them.
    before = int(h.diag_value('bottleneck_samples'))

    def five_more():
        h.sample(50.0, 15.0)
        return int(h.diag_value('bottleneck_samples')) >= before + 5
    assert h.spin_until(five_more)
    count = len(h.status)
    assert h.spin_until(lambda: len(h.status) > count)
    assert h.status[-1].skipped_for_teammate == 1 and h.status[-1].drops == 0
    assert h.own_claims(DropIntent.KIND_INTENT) == [] and h.goals == []
    assert h.node.simulated_dispenser.device.counters['drops'] == 0


def test_backtrack_goal_then_drop_at_the_junction_behind(harness_factory):
    h = harness_factory('backtrack')
    trail = irm_of('spot1', now_ns=h.node.get_clock().now().nanoseconds)
    add_trail(trail, 'spot1', [(70.0, 25.0, 'junction'), (80.0, 22.0), (90.0, 18.0)])
    h.irm_pub.publish(delta_of(trail, 'spot1'))
    assert h.spin_until(lambda: h.diag_value('irm_deltas') == '1')

    def proposed():
        h.sample(95.0, 15.0)
        return len([g for g in h.goals if g.active]) >= 2  # proposed, and republished
    assert h.spin_until(proposed)
    goal = h.goals[0]
    assert (goal.source, goal.active, goal.label) == (
        GoalProposal.SOURCE_DROP_BACKTRACK, True, 'spot1/bc/0')
    assert (goal.pose.position.x, goal.header.frame_id) == (70.0, 'map')
    assert h.spin_until(lambda: h.status and h.status[-1].phase == NcdsStatus.PHASE_BACKTRACKING)
    assert h.own_claims(DropIntent.KIND_INTENT) == []

    def dropped():
        h.pose(70.5)
        return bool(h.own_claims(DropIntent.KIND_DROPPED))
    assert h.spin_until(dropped)
    intent = h.own_claims(DropIntent.KIND_INTENT)[0]
    done = h.own_claims(DropIntent.KIND_DROPPED)[0]
    assert intent.position.x == done.position.x == 70.5
    assert any(g.active and g.label == 'hold' and g.pose.position.x == 70.5 for g in h.goals)
    assert h.spin_until(lambda: h.goals and not h.goals[-1].active)
    assert h.spin_until(lambda: h.status and h.status[-1].backtracks == 1)
    assert h.status[-1].drops == 1 and h.status[-1].phase == NcdsStatus.PHASE_IDLE
    assert h.spin_until(lambda: bool(h.radios))
    assert (h.radios[-1].id, h.radios[-1].position.x) == ('spot1/radio0', 70.5)


def test_malformed_irm_record_is_counted_not_fatal(harness_factory):
    h = harness_factory('bad_irm')
    h.irm_pub.publish(IrmDelta(origin='spot2', nodes=[IrmNode(id='x', type=99)]))
    assert h.spin_until(lambda: h.diag_value('irm_rejected_records') == '1')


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
    assert "'comms_floor_snr_db' = 25.0" in text and "'drop_below_snr_db' = 23.0" in text


def test_start_up_does_not_log_a_retune(context, capfd):
    node = NcdsDriverNode(context=context, cli_args=['--ros-args', '-r',
                                                     f'__ns:=/ncds_test_{os.getpid()}_quiet'])
    node.destroy_node()
    assert 'retuned' not in capfd.readouterr().err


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
    params.write_text('/typo/ncds_driver:\n  ros__parameters:\n    backtrack_range: 5.0\n')
    code = main(['ncds_driver', '--ros-args', '--params-file', str(params),
                 '-r', '__ns:=/typo'])
    assert code == 2
    assert "did you mean 'backtrack_range_m'?" in capsys.readouterr().err


def test_bottleneck_without_this_robot_or_pose_in_another_frame_is_counted(harness_factory):
    h = harness_factory('inputs')

    def counted():
        h.sample(50.0, 15.0, robot='spot2')
        h.sample(50.0, 30.0, frame_id='odom')
        return h.diag_value('no_own_bottleneck') not in (None, '0') and \
            h.diag_value('rejected_poses') not in (None, '0')
    assert h.spin_until(counted)
    assert h.own_claims(DropIntent.KIND_INTENT) == []


def test_non_finite_pose_is_rejected_and_the_last_good_pose_still_decides(harness_factory):
    h = harness_factory('nan_pose')

    def announced():
        h.pose(50.0)
        h.spin_until(lambda: False, 0.02)
        h.pose(math.nan)
        h.spin_until(lambda: h.diag_value('rejected_poses') not in (None, '0'))
        h.snr_pub.publish(BottleneckSnrArray(robots=[BottleneckSnr(node_id='spot1',
                                                                   snr_db=15.0)]))
        return bool(h.own_claims(DropIntent.KIND_INTENT))
    assert h.spin_until(announced)
    assert h.own_claims(DropIntent.KIND_INTENT)[0].position.x == 50.0
    assert h.spin_until(lambda: h.diag_value('bottleneck_samples') not in (None, '0'))
    assert h.diag_value('no_own_bottleneck') == '0'


def test_every_scheduler_phase_has_its_message_constant_of_the_same_name():
    from achord_msgs.names import ncds_phase_name
    from achord_ncds.convert import PHASE_TO_MSG
    from achord_ncds.drop_scheduler import Phase
    assert {p: ncds_phase_name(PHASE_TO_MSG[p]) for p in Phase} == {p: p.name for p in Phase}
