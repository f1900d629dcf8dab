"""
The installed data_reporter executable in separate processes, killed with SIGKILL.

The test process plays the local publisher and subscriber (and, for the receiver-only tests,
the peer): it publishes with the data classes' QoS, so the key/mission-critical publishers
are transient-local as in a deployment.
"""

from dataclasses import replace
import os
import signal
import subprocess
import time

from achord_common import qos
from achord_common.data_classes import DataClass
from achord_common.link_status_auth import LinkStatusSigner
from achord_common.team_key import require_key
from achord_common.testing import fresh_context, spin_until, team_key
from achord_data_reporter import convert
from achord_data_reporter.envelope_auth import EndToEndAuth
from achord_data_reporter.records import EnvelopeData
from achord_msgs.msg import Ack, BufferStatus, Envelope, LinkStatus, PeerLink
from diagnostic_msgs.msg import DiagnosticArray
from ament_index_python.packages import get_package_prefix, PackageNotFoundError
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import serialize_message
from std_msgs.msg import String


def _executable():
    try:
        prefix = get_package_prefix('achord_data_reporter')
    except PackageNotFoundError:
        return None
    path = os.path.join(prefix, 'lib', 'achord_data_reporter', 'data_reporter')
    return path if os.access(path, os.X_OK) else None


EXE = _executable()
pytestmark = pytest.mark.skipif(
    EXE is None, reason='data_reporter is not installed (colcon build the package first)')

SPOT_PARAMS = """/**:
  ros__parameters:
    robot_id: spot1
    store_dir: {store}
    key_file: {key}
    status_period_s: 0.2
    min_rto_s: 0.1
    topic_names: [chatter, artifacts]
    topics.chatter.type: std_msgs/msg/String
    topics.chatter.data_class: key
    topics.chatter.destinations: [base]
    topics.chatter.qos.depth: {depth}
    topics.artifacts.type: std_msgs/msg/String
    topics.artifacts.data_class: mission-critical
    topics.artifacts.destinations: [base]
    topics.artifacts.codec: {codec}
"""
BASE_PARAMS = """/**:
  ros__parameters:
    robot_id: base
    store_dir: {store}
    key_file: {key}
    status_period_s: 0.2
    topic_names: [chatter]
    topics.chatter.type: std_msgs/msg/String
    topics.chatter.qos.depth: {depth}
"""
# Key history depth of the test's topic on every hop: a restart on a slow machine must fit in
# what the transient-local publishers keep (the default is 100).
DEPTH = 1000
KEY_DEEP = qos.profile_for(DataClass.KEY, {'depth': DEPTH})


class Reporter:
    """One data_reporter process."""

    def __init__(self, tmp_path, name, params, ns, remaps):
        self.params_file = tmp_path / f'{name}.yaml'
        self.params_file.write_text(params)
        self.log_path = tmp_path / f'{name}.log'
        self.args = [EXE, '--ros-args', '--params-file', str(self.params_file),
                     '-r', f'__ns:={ns}']
        for remap in remaps:
            self.args += ['-r', remap]
        self.proc = None
        self.starts = 0

    def start(self):
        self.starts += 1
        log = open(self.log_path, 'a')
        log.write(f'--- start {self.starts}\n')
        log.flush()
        self.proc = subprocess.Popen(self.args, stdout=log, stderr=subprocess.STDOUT)
        log.close()

    def kill9(self):
        self.proc.send_signal(signal.SIGKILL)
        assert self.proc.wait(timeout=10) == -signal.SIGKILL

    def stop(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def log(self):
        return self.log_path.read_text() if self.log_path.exists() else ''


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


class World:
    """Namespaces, the probe node and the reporter processes of one test."""

    def __init__(self, ctx, tmp_path, codec='none'):
        self.root = f'/dr_proc_{os.getpid()}_{time.monotonic_ns() % 10**7}'
        self.spot_ns, self.base_ns = f'{self.root}/spot1', f'{self.root}/base'
        store = tmp_path / 'store'
        key = team_key(tmp_path)
        spot_params = SPOT_PARAMS.format(store=store, codec=codec, depth=DEPTH, key=key)
        self.spot = Reporter(tmp_path, 'spot1', spot_params, self.spot_ns,
                             [f'achord/outbox:={self.base_ns}/achord/inbox'])
        base_params = BASE_PARAMS.format(store=store, depth=DEPTH, key=key)
        self.base = Reporter(tmp_path, 'base', base_params, self.base_ns,
                             [f'achord/ack_out:={self.spot_ns}/achord/ack_in'])
        self.probe = Node('probe', namespace=self.root, context=ctx)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.probe)
        self.got = {'chatter': [], 'artifacts': []}

    def listen_deliveries(self):
        for name in self.got:
            self.probe.create_subscription(
                String, f'base/spot1/{name}', lambda m, n=name: self.got[n].append(m.data),
                KEY_DEEP if name == 'chatter' else qos.MISSION_CRITICAL)

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)

    def spin_until(self, predicate, deadline_s):
        return spin_until(self.executor, predicate, deadline_s, step_s=0.02)

    def close(self):
        for proc in (self.spot, self.base):
            proc.stop()
        self.executor.remove_node(self.probe)
        self.probe.destroy_node()


def _exactly_once_across_a_kill(context, tmp_path, victim_name):
    w = World(context, tmp_path)
    chatter = w.probe.create_publisher(String, 'spot1/chatter', KEY_DEEP)
    artifacts = w.probe.create_publisher(String, 'spot1/artifacts', qos.MISSION_CRITICAL)
    w.listen_deliveries()
    health = {}

    def on_diagnostics(msg):
        for status in msg.status:
            if status.name.startswith(w.root):
                health[status.name] = {kv.key: kv.value for kv in status.values}
    w.probe.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, qos.STATUS)
    victim = getattr(w, victim_name)
    n, kill_at = 200, 100
    try:
        w.base.start()
        w.spot.start()

        def both_up():
            return (chatter.get_subscription_count() > 0 and
                    w.probe.count_subscribers(f'{w.base_ns}/achord/inbox') > 0 and
                    w.probe.count_subscribers(f'{w.spot_ns}/achord/ack_in') > 0)
        assert w.spin_until(both_up, 60.0), w.spot.log() + w.base.log()
        for i in range(n):
            chatter.publish(String(data=f'c{i}'))
            artifacts.publish(String(data=f'a{i}'))
            w.spin(1 / 40)  # 40 messages/s per topic
            if i == kill_at:
                # Kill while data flows (a slow machine may still be matching endpoints).
                assert w.spin_until(lambda: w.got['chatter'], 30.0), (
                    'nothing crossed before the kill:\n' + victim.log())
                victim.kill9()
                victim.start()

        def complete():
            return len(w.got['chatter']) >= n and len(w.got['artifacts']) >= n
        w.spin_until(complete, 60.0)
        w.spin(1.0)  # anything duplicated late would show up now
        detail = f'\nspot1 log:\n{w.spot.log()}\nbase log:\n{w.base.log()}'
        assert w.got['chatter'] == [f'c{i}' for i in range(n)], detail
        assert sorted(w.got['artifacts']) == sorted(f'a{i}' for i in range(n)), detail
        assert victim.starts == 2
        spot = health.get(f'{w.spot_ns}/data_reporter: data reporter', {})
        print('spot1 counters after the run:', spot)
        if victim_name == 'spot':
            # The restarted reporter got the publisher's history again and dropped what it
            # had committed before the kill.
            assert int(spot.get('local_replays_dropped', '0')) > 0, spot
    finally:
        w.close()


def test_exactly_once_across_kill_9_of_the_sender(context, tmp_path):
    _exactly_once_across_a_kill(context, tmp_path, 'spot')


def test_exactly_once_across_kill_9_of_the_receiver(context, tmp_path):
    _exactly_once_across_a_kill(context, tmp_path, 'base')


def _envelope(seq, data_class, topic, text, key_file):
    """Return an Envelope from 'spot1' as its reporter sends it, tagged with the team key."""
    raw = serialize_message(String(data=text))
    env = EnvelopeData('spot1', 'base', topic, 'std_msgs/msg/String', data_class, seq, 0,
                       len(raw), raw, 0.0)
    auth = EndToEndAuth(require_key({'key_file': key_file}, what='test'))
    return convert.to_envelope(replace(env, auth=auth.sign_envelope(env)))


def test_key_waits_in_order_and_mission_critical_is_not_blocked(context, tmp_path):
    w = World(context, tmp_path)
    key = team_key(tmp_path)
    inbox = w.probe.create_publisher(Envelope, 'base/achord/inbox', qos.TRANSPORT)
    acks = []
    w.probe.create_subscription(Ack, 'spot1/achord/ack_in', acks.append, qos.TRANSPORT)
    w.listen_deliveries()
    try:
        w.base.start()
        assert w.spin_until(lambda: inbox.get_subscription_count() > 0, 20.0), w.base.log()
        for seq in (2, 3):
            inbox.publish(_envelope(seq, Envelope.DATA_CLASS_KEY, 'chatter', f'c{seq}', key))
            inbox.publish(_envelope(seq, Envelope.DATA_CLASS_MISSION_CRITICAL, 'artifacts',
                                    f'a{seq}', key))
        assert w.spin_until(lambda: len(w.got['artifacts']) == 2, 20.0), w.base.log()

        def acked_above_gap():
            return any(a.topic == 'chatter' and a.cumulative == 0 and
                       [(r.first, r.last) for r in a.ranges] == [(2, 3)] for a in acks)
        assert w.spin_until(acked_above_gap, 10.0)
        assert w.got['chatter'] == [], 'key data must wait for seq 1'
        inbox.publish(_envelope(1, Envelope.DATA_CLASS_KEY, 'chatter', 'c1', key))
        assert w.spin_until(lambda: len(w.got['chatter']) == 3, 10.0)
        assert w.got['chatter'] == ['c1', 'c2', 'c3']
        assert sorted(w.got['artifacts']) == ['a2', 'a3']
        assert w.spin_until(lambda: any(a.topic == 'chatter' and a.cumulative == 3
                                        for a in acks), 10.0)
    finally:
        w.close()


def test_buffer_bytes_are_exact_and_reconnect_is_paced(context, tmp_path):
    w = World(context, tmp_path)
    chatter = w.probe.create_publisher(String, 'spot1/chatter', qos.KEY)
    artifacts = w.probe.create_publisher(String, 'spot1/artifacts', qos.MISSION_CRITICAL)
    link = w.probe.create_publisher(LinkStatus, 'spot1/link_status', qos.STATUS)
    status = []
    w.probe.create_subscription(BufferStatus, 'spot1/buffer_status', status.append, qos.STATUS)
    arrivals = []
    w.probe.create_subscription(
        Envelope, 'base/achord/inbox',
        lambda e: arrivals.append((time.monotonic(), len(e.payload) + 96, e.topic, e.seq,
                                   len(e.payload))),
        qos.TRANSPORT)
    rate = 40_000.0
    # The reporter takes link_status tagged with the team key only, as its bridge sends it.
    signer = LinkStatusSigner(require_key({'key_file': team_key(tmp_path)}, what=''),
                              epoch=time.time_ns())

    def report(connected):
        msg = LinkStatus(robot='spot1', peers=[PeerLink(
            peer='base', connected=connected, send_rate_bytes_per_s=rate, queued_bytes=0)])
        signer.sign(msg)
        link.publish(msg)

    try:
        w.spot.start()
        assert w.spin_until(lambda: link.get_subscription_count() > 0, 20.0), w.spot.log()
        report(False)
        w.spin(0.5)
        texts = [f'artifact {i} ' * 40 for i in range(60)]
        for text in texts:
            artifacts.publish(String(data=text))
            chatter.publish(String(data=text))

        def all_queued():
            report(False)
            return status and status[-1].total_messages == 120
        assert w.spin_until(all_queued, 20.0), w.spot.log()
        queued_bytes = status[-1].total_bytes
        assert arrivals == [], 'nothing may be sent while the peer is unreachable'
        start = time.monotonic()
        end = start + 3.0
        while time.monotonic() < end:
            report(True)
            w.spin(0.2)
        sent = sum(a[1] for a in arrivals)
        # The window is 1 s of the rate; each report says the bridge holds nothing again.
        assert 0 < sent <= rate * 3.0 + rate * 1.0 + 5000, sent
        topics = [a[2] for a in arrivals]
        assert topics[:20] == ['artifacts'] * 20, 'mission-critical goes first'
        # Exact bytes: what was reported queued is what the queues then sent, copy by copy.
        first_copies = {}
        for _, _, topic, seq, payload_len in arrivals:
            first_copies.setdefault((topic, seq), payload_len)
        assert len(first_copies) == 120
        assert queued_bytes == sum(first_copies.values())
    finally:
        w.close()
