"""Two data_reporter nodes wired directly over DDS (no bridge), real rclpy, one process."""

import contextlib
from dataclasses import replace
import os
import time

from achord_common import qos
from achord_common.data_classes import DataClass
from achord_common.link_status_auth import LinkStatusSigner
from achord_common.param_spec import ParameterError
from achord_common.team_key import require_key
from achord_common.testing import fresh_context, spin_until, team_key
from achord_data_reporter import convert
from achord_data_reporter.envelope_auth import EndToEndAuth
from achord_data_reporter.node import DataReporterNode
from achord_data_reporter.records import EnvelopeData
from achord_msgs.msg import BufferStatus, Envelope, LinkStatus, PeerLink
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_msgs.msg import String

DEADLINE_S = 15.0


@pytest.fixture
def context():
    with fresh_context() as ctx:
        yield ctx


def _spin_until(executor, predicate, deadline_s=DEADLINE_S):
    return spin_until(executor, predicate, deadline_s, step_s=0.02)


def _args(ns, params, remaps=()):
    args = ['--ros-args', '-r', f'__ns:={ns}']
    for remap in remaps:
        args += ['-r', remap]
    for param in params:
        args += ['-p', param]
    return args


SPOT_TOPICS = [
    'topic_names:=[chatter,artifacts]',
    'topics.chatter.type:=std_msgs/msg/String', 'topics.chatter.data_class:=key',
    'topics.chatter.destinations:=[base]',
    'topics.artifacts.type:=std_msgs/msg/String',
    'topics.artifacts.data_class:=mission-critical', 'topics.artifacts.codec:=none',
    'topics.artifacts.destinations:=[base]',
]


class Wired:
    """spot1 -> base over DDS: spot1's outbox is base's inbox, base's ack_out spot1's ack_in."""

    def __init__(self, ctx, tmp_path, *, connect_acks=True, extra=(), base_extra=()):
        root = f'/dr_node_{os.getpid()}_{time.monotonic_ns() % 10**6}'
        self.spot_ns, self.base_ns = f'{root}/spot1', f'{root}/base'
        ack_target = f'{self.spot_ns}/achord/ack_in' if connect_acks else f'{root}/nowhere'
        store = f'store_dir:={tmp_path}'
        key = f'key_file:={team_key(tmp_path)}'
        self.spot = DataReporterNode(context=ctx, cli_args=_args(
            self.spot_ns, ['robot_id:=spot1', store, key, 'status_period_s:=0.2',
                           *SPOT_TOPICS, *extra],
            [f'achord/outbox:={self.base_ns}/achord/inbox']))
        self.base = DataReporterNode(context=ctx, cli_args=_args(
            self.base_ns, ['robot_id:=base', store, key, 'status_period_s:=0.2', *base_extra],
            [f'achord/ack_out:={ack_target}']))
        self.probe = Node('probe', namespace=root, context=ctx)
        self.chatter = self.probe.create_publisher(String, 'spot1/chatter', qos.KEY)
        self.artifacts = self.probe.create_publisher(String, 'spot1/artifacts',
                                                     qos.MISSION_CRITICAL)
        self.got = {'chatter': [], 'artifacts': []}
        for name in self.got:
            self.probe.create_subscription(
                String, f'base/spot1/{name}',
                lambda m, name=name: self.got[name].append(m.data),
                qos.KEY if name == 'chatter' else qos.MISSION_CRITICAL)
        self.status = []
        self.probe.create_subscription(BufferStatus, 'spot1/buffer_status',
                                       self.status.append, qos.STATUS)
        self.diagnostics = []
        self.probe.create_subscription(DiagnosticArray, '/diagnostics',
                                       self.diagnostics.append, qos.STATUS)
        self.executor = SingleThreadedExecutor(context=ctx)
        for node in (self.spot, self.base, self.probe):
            self.executor.add_node(node)

    def close(self):
        for node in (self.spot, self.base, self.probe):
            self.executor.remove_node(node)
            node.destroy_node()


def test_key_and_mission_critical_data_cross_and_queues_drain(context, tmp_path):
    w = Wired(context, tmp_path)
    try:
        for i in range(30):
            w.chatter.publish(String(data=f'c{i}'))
            w.artifacts.publish(String(data=f'a{i}'))
        assert _spin_until(w.executor, lambda: len(w.got['chatter']) >= 30
                           and len(w.got['artifacts']) >= 30)
        assert w.got['chatter'] == [f'c{i}' for i in range(30)]
        assert sorted(w.got['artifacts']) == sorted(f'a{i}' for i in range(30))

        def drained():
            return w.status and w.status[-1].total_bytes == 0 and all(
                t.queued_messages == 0 for t in w.status[-1].topics)
        assert _spin_until(w.executor, drained)
        assert w.spot.core.counters['acked_messages'] == 60
    finally:
        w.close()


def test_buffer_bytes_are_exact_while_acks_do_not_come_back(context, tmp_path):
    w = Wired(context, tmp_path, connect_acks=False)
    try:
        for i in range(12):
            w.chatter.publish(String(data=f'message {i}' * (i + 1)))
        assert _spin_until(w.executor, lambda: len(w.got['chatter']) == 12)
        expected = sum(len(item.payload)
                       for item in w.spot.core._queues[('base', 'chatter')].items())
        w.status.clear()

        def reported():
            return any(t.topic == 'chatter' and t.queued_messages == 12
                       for s in w.status for t in s.topics)
        assert _spin_until(w.executor, reported)
        entry = [t for t in w.status[-1].topics if t.topic == 'chatter'][0]
        assert entry.queued_bytes == expected > 0
        assert entry.eta_s == float('inf') and w.status[-1].total_eta_s == float('inf')
    finally:
        w.close()


def test_a_topic_type_that_does_not_exist_stops_start_up_naming_it(context, tmp_path):
    with pytest.raises(ParameterError, match="'topics.bogus.type' = 'nope_msgs/msg/Nothing'"):
        DataReporterNode(context=context, cli_args=_args('/dr_badtype', [
            'robot_id:=spot1', f'store_dir:={tmp_path}', 'topic_names:=[bogus]',
            'topics.bogus.type:=nope_msgs/msg/Nothing', 'topics.bogus.destinations:=[base]']))
    # Nothing was locked: a corrected node starts on the same store.
    node = DataReporterNode(context=context, cli_args=_args('/dr_badtype', [
        'robot_id:=spot1', f'store_dir:={tmp_path}', 'topic_names:=[ok]',
        'topics.ok.type:=std_msgs/msg/String', 'topics.ok.destinations:=[base]',
        'allow_unauthenticated:=true']))
    node.destroy_node()


def _signed(tmp_path, env: EnvelopeData, key_file=None) -> Envelope:
    auth = EndToEndAuth(require_key({'key_file': key_file or team_key(tmp_path)}, what=''))
    return convert.to_envelope(replace(env, auth=auth.sign_envelope(env)))


def test_envelopes_for_another_robot_and_bad_payloads_are_counted(context, tmp_path):
    w = Wired(context, tmp_path)
    try:
        pub = w.probe.create_publisher(Envelope, 'base/achord/inbox', qos.TRANSPORT)
        # Authentic (signed with the team key), but wrong in what they carry.
        bad = [_signed(tmp_path, EnvelopeData('spot9', 'spot2', 'x', 'std_msgs/msg/String', 1,
                                              1, 0, 3, b'abc', 0.0, 5, 1)),
               _signed(tmp_path, EnvelopeData('spot9', 'base', 'x', 'std_msgs/msg/String', 1,
                                              1, 1, 30, b'not bzip2', 0.0, 5, 1)),
               _signed(tmp_path, EnvelopeData('spot9', 'base', 'y', 'nope_msgs/msg/Nothing',
                                              2, 1, 0, 3, b'abc', 0.0, 5, 1))]
        counters = w.base.core.counters

        def counted():
            for env in bad:
                pub.publish(env)
            return (counters['envelopes_not_for_us'] and counters['decompress_failed']
                    and counters['unknown_type'])
        assert _spin_until(w.executor, counted)
        assert w.base.core.counters['delivered'] == 0
    finally:
        w.close()


def test_envelopes_with_names_no_topic_can_take_are_counted_not_fatal(context, tmp_path):
    w = Wired(context, tmp_path)
    try:
        pub = w.probe.create_publisher(Envelope, 'base/achord/inbox', qos.TRANSPORT)
        # Authentic, but its source or topic would render no valid republish topic name
        # (or, with an empty source, an absolute one outside the namespace).
        bad = [_signed(tmp_path, EnvelopeData(source, 'base', topic, 'std_msgs/msg/String',
                                              1, 1, 0, 8, b'\0\1\0\0\1\0\0\0', 0.0, 5, 1))
               for source, topic in (('spot1', 'bad name'), ('spot1', 'a//b'),
                                     ('x y', 'chatter'), ('', 'chatter'), ('spot1', ''))]
        counters = w.base.core.counters

        def counted():
            for env in bad:
                pub.publish(env)
            return counters['invalid_names'] >= len(bad)
        assert _spin_until(w.executor, counted)
        assert counters['delivered'] == 0 and not w.base._republishers
        w.chatter.publish(String(data='still running'))
        assert _spin_until(w.executor, lambda: w.got['chatter'] == ['still running'])
    finally:
        w.close()


def test_forged_and_unsigned_envelopes_are_rejected_and_raise_an_error(context, tmp_path):
    w = Wired(context, tmp_path)
    try:
        pub = w.probe.create_publisher(Envelope, 'base/achord/inbox', qos.TRANSPORT)
        other_key = tmp_path / 'other'
        other_key.mkdir()
        env = EnvelopeData('spot1', 'base', 'chatter', 'std_msgs/msg/String', 1, 1, 0, 3,
                           b'abc', 0.0, 5, 1)
        unsigned = convert.to_envelope(env)
        forged = _signed(tmp_path, env, key_file=team_key(other_key))
        counters = w.base.core.counters

        def counted():
            pub.publish(unsigned)
            pub.publish(forged)
            return counters['envelopes_unauthenticated'] and counters['envelopes_bad_auth']
        assert _spin_until(w.executor, counted)
        assert counters['delivered'] == 0 and not w.base.core.health()['receive_streams']
        assert not w.base._republishers, 'a forgery must not create a republisher'

        def error_level():
            return any(s.level == DiagnosticStatus.ERROR and 'envelopes_bad_auth' in s.message
                       for d in w.diagnostics for s in d.status
                       if s.name.startswith(w.base_ns))
        assert _spin_until(w.executor, error_level)
        w.chatter.publish(String(data='real'))
        assert _spin_until(w.executor, lambda: w.got['chatter'] == ['real'])
    finally:
        w.close()


def test_a_reporter_without_key_file_refuses_to_start_unless_allowed(context, tmp_path):
    with pytest.raises(ParameterError, match="parameter 'key_file' is not set"):
        DataReporterNode(context=context, cli_args=_args('/dr_nokey', [
            'robot_id:=spot1', f'store_dir:={tmp_path}']))
    node = DataReporterNode(context=context, cli_args=_args('/dr_open', [
        'robot_id:=spot1', f'store_dir:={tmp_path}', 'allow_unauthenticated:=true']))
    try:
        assert not node.core.auth.enabled
    finally:
        node.destroy_node()


def test_wrong_parameter_stops_start_up_naming_it(context, tmp_path):
    with pytest.raises(ParameterError, match="'topics.chatter.data_class' = 'fast'"):
        DataReporterNode(context=context, cli_args=_args('/dr_bad', [
            'robot_id:=spot1', f'store_dir:={tmp_path}', 'topic_names:=[chatter]',
            f'key_file:={team_key(tmp_path)}',
            'topics.chatter.type:=std_msgs/msg/String', 'topics.chatter.data_class:=fast']))
    with pytest.raises(ParameterError, match="'robot_id'"):
        DataReporterNode(context=context, cli_args=_args('/dr_bad2', [f'store_dir:={tmp_path}']))
    with pytest.raises(ParameterError, match='mission-critical data is never shed'):
        DataReporterNode(context=context, cli_args=_args('/dr_bad3', [
            'robot_id:=spot1', f'store_dir:={tmp_path}', 'topic_names:=[a]',
            'topics.a.type:=std_msgs/msg/String', 'topics.a.data_class:=mission-critical',
            'topics.a.max_messages:=10']))


def test_a_topic_listed_twice_stops_start_up_naming_topic_names(context, tmp_path):
    with pytest.raises(ParameterError, match="'topic_names' = .* lists a topic twice"):
        DataReporterNode(context=context, cli_args=_args('/dr_twice', [
            'robot_id:=spot1', f'store_dir:={tmp_path}', 'topic_names:=[a,a]',
            'allow_unauthenticated:=true', 'topics.a.type:=std_msgs/msg/String']))


def test_topic_qos_overrides_reach_the_local_subscription(context, tmp_path):
    w = Wired(context, tmp_path, extra=['topics.chatter.qos.depth:=500'])
    try:
        subs = {s.topic_name: s.qos_profile for s in w.spot.subscriptions}
        assert subs[f'{w.spot_ns}/chatter'].depth == 500
        assert subs[f'{w.spot_ns}/artifacts'].history.name == 'KEEP_ALL'
    finally:
        w.close()


def test_diagnostics_count_the_transport_endpoints_and_flag_a_missing_one(
        context, tmp_path, monkeypatch):
    import achord_data_reporter.node as node_module
    monkeypatch.setattr(node_module, 'TRANSPORT_GRACE_S', 0.0)
    w = Wired(context, tmp_path, connect_acks=False)  # nothing publishes spot1's ack_in
    try:
        def spot_status():
            for array in reversed(w.diagnostics):
                for status in array.status:
                    if status.name.startswith(w.spot.get_fully_qualified_name()):
                        return status, {kv.key: kv.value for kv in status.values}
            return None, {}

        def flagged():
            status, values = spot_status()
            return status is not None and values.get('matched.achord/outbox') == '1' and \
                'no transport (mm_bridge) matched on achord/ack_in' in status.message
        assert _spin_until(w.executor, flagged), spot_status()
        assert spot_status()[0].level == b'\x01'
        assert spot_status()[1]['matched.achord/ack_in'] == '0'
        # The local publishers it reads from (the probe's): a reporter that takes nothing
        # shows whether it sees one at all.
        assert _spin_until(w.executor, lambda: spot_status()[1].get('publishers.chatter') == '1'
                           and spot_status()[1].get('publishers.artifacts') == '1')
    finally:
        w.close()


@contextlib.contextmanager
def _slow_listener(namespace, topic, got):
    """Run a subscriber in another participant, reliable keep-all, 2 ms per message."""
    import threading

    from achord_common.data_classes import History, qos_spec
    from achord_common.testing import fresh_context as other_context

    with other_context() as sub_ctx:
        # Another participant (not intra-process), reliable keep-all: it wants every message.
        listener = Node('slow', namespace=namespace, context=sub_ctx)
        profile = qos.to_profile(qos_spec(DataClass.KEY, {'history': History.KEEP_ALL.value}))

        def slow(msg):
            time.sleep(0.002)
            got.append(msg.data)
        listener.create_subscription(String, topic, slow, profile)
        sub_exec = SingleThreadedExecutor(context=sub_ctx)
        sub_exec.add_node(listener)
        stop = threading.Event()
        thread = threading.Thread(target=lambda: [sub_exec.spin_once(timeout_sec=0.05)
                                                  for _ in iter(stop.is_set, True)])
        thread.start()
        try:
            yield
        finally:
            stop.set()
            thread.join()
            listener.destroy_node()


def _slow_subscriber_run(context, tmp_path, n):
    """Hold seq 2..n at the base, then send seq 1: n deliveries at once to a slow subscriber."""
    from rclpy.serialization import serialize_message

    root = f'/dr_slow_{os.getpid()}_{time.monotonic_ns() % 10**6}'
    base = DataReporterNode(context=context, cli_args=_args(
        f'{root}/base', ['robot_id:=base', f'store_dir:={tmp_path}', 'status_period_s:=0.2',
                         'allow_unauthenticated:=true', 'republish_depth:=100']))
    probe = Node('probe', namespace=root, context=context)
    inbox = probe.create_publisher(Envelope, 'base/achord/inbox', qos.TRANSPORT)
    executor = SingleThreadedExecutor(context=context)
    for node in (base, probe):
        executor.add_node(node)
    got = []
    with _slow_listener(root, 'base/spot1/chatter', got):
        def envelope(seq):
            raw = serialize_message(String(data=f'm{seq:05d}'.ljust(4000, '.')))
            return Envelope(source='spot1', destination='base', topic='chatter',
                            type_name='std_msgs/msg/String', data_class=1, seq=seq,
                            codec=0, raw_size=len(raw), payload=raw, epoch=5)
        assert _spin_until(executor, lambda: inbox.get_subscription_count() > 0)
        for seq in range(2, n + 1):
            inbox.publish(envelope(seq))
        assert _spin_until(executor, lambda: base.core.counters['held'] == n - 1)
        # The republisher exists once the first Envelope arrived: wait for the match.
        pub = base._republishers[('spot1', 'chatter')]
        assert _spin_until(executor, lambda: pub.get_subscription_count() == 1)
        inbox.publish(envelope(1))
        _spin_until(executor, lambda: len(got) >= n and len(base._local) == 0,
                    deadline_s=40.0)
        _spin_until(executor, lambda: False, deadline_s=0.5)
    counters = dict(base.core.counters)
    peak = (base._local.peak_waiting, base._local.peak_unacked)
    executor.remove_node(base)
    base.destroy_node()
    return got, counters, peak


def test_a_slow_local_subscriber_gets_every_acknowledged_message(context, tmp_path):
    n = 600
    got, counters, peak = _slow_subscriber_run(context, tmp_path, n)
    assert counters['delivered'] == n  # every one acknowledged end to end
    assert got == [f'm{seq:05d}'.ljust(4000, '.') for seq in range(1, n + 1)]
    waiting, unacked = peak
    # The burst waited for the subscriber's acknowledgements instead of overrunning the
    # republisher's keep-last-100 history.
    assert waiting == n and unacked <= 100


def test_a_slow_local_subscriber_holds_back_its_sources_within_the_waiting_bound(
        context, tmp_path):
    bound, n = 65536, 120
    fast_resend = ['initial_rto_s:=0.2', 'min_rto_s:=0.1', 'max_rto_s:=1.0']
    w = Wired(context, tmp_path, extra=fast_resend,
              base_extra=[f'max_local_waiting_bytes:={bound}'])
    got = []
    with _slow_listener(w.base_ns, 'spot1/chatter', got):
        try:
            w.chatter.publish(String(data='first'))
            assert _spin_until(w.executor, lambda: got == ['first'])
            sent = ['first'] + [f'm{i:05d}'.ljust(4000, '.') for i in range(n)]
            for i, data in enumerate(sent[1:]):
                w.chatter.publish(String(data=data))
                if i % 20 == 19:  # within the local subscription's keep-last depth
                    assert _spin_until(w.executor, lambda: w.spot.core.counters[
                        'local_messages'] == i + 2)
            _spin_until(w.executor, lambda: len(got) >= len(sent) and w.spot.core.counters[
                'acked_messages'] == len(sent), deadline_s=60.0)
        finally:
            w.close()
    assert got == sent  # every one, in order
    assert w.spot.core.counters['acked_messages'] == len(sent)
    assert w.base.core.counters['refused_local_waiting'] > 0, 'the sources were held back'
    assert w.base._local.peak_bytes <= bound + 4100  # plus one message at most


def test_a_message_above_the_limit_is_refused_and_the_stream_behind_it_continues(
        context, tmp_path):
    w = Wired(context, tmp_path, extra=['max_message_bytes:=4096'])
    try:
        w.chatter.publish(String(data='before'))
        w.chatter.publish(String(data='x' * 5000))  # over 4096 bytes serialized
        for i in range(5):
            w.chatter.publish(String(data=f'after {i}'))
        assert _spin_until(w.executor, lambda: len(w.got['chatter']) >= 6)
        _spin_until(w.executor, lambda: False, deadline_s=0.3)
        assert w.got['chatter'] == ['before'] + [f'after {i}' for i in range(5)]
        assert w.spot.core.counters['local_too_large'] == 1
        assert _spin_until(w.executor, lambda: w.status and w.status[-1].total_messages == 0)

        def flagged():
            return any(s.name.startswith(w.spot_ns) and 'local_too_large' in s.message
                       for d in w.diagnostics for s in d.status)
        assert _spin_until(w.executor, flagged)
    finally:
        w.close()


def test_a_message_above_the_receivers_limit_is_refused_counted_and_never_blocks(
        context, tmp_path):
    w = Wired(context, tmp_path, base_extra=['max_message_bytes:=4096'])
    try:
        w.chatter.publish(String(data='before'))
        w.chatter.publish(String(data='x' * 5000))  # taken by spot1, refused by the base
        for i in range(3):
            w.chatter.publish(String(data=f'after {i}'))
        assert _spin_until(w.executor, lambda: w.spot.core.counters['acked_messages'] == 4)
        w.chatter.publish(String(data='y' * 5000))  # now known: sent withheld
        w.chatter.publish(String(data='last'))
        assert _spin_until(w.executor, lambda: len(w.got['chatter']) >= 5
                           and w.spot.core.counters['refused_too_large'] == 2)
        assert w.got['chatter'] == ['before'] + [f'after {i}' for i in range(3)] + ['last']
        assert w.base.core.counters['payload_too_large'] == 1
        assert w.base.core.counters['withheld_too_large'] == 1
        assert _spin_until(w.executor, lambda: w.status and w.status[-1].total_messages == 0)

        def flagged(ns, counter):
            return any(s.name.startswith(ns + '/') and s.level == s.ERROR and counter in s.message
                       for d in w.diagnostics for s in d.status)
        assert _spin_until(w.executor, lambda: flagged(w.spot_ns, 'refused_too_large')
                           and flagged(w.base_ns, 'payload_too_large'))
    finally:
        w.close()


def test_queue_bounds_shed_with_a_count_and_a_warning_naming_the_topic(context, tmp_path):
    w = Wired(context, tmp_path, connect_acks=False, extra=['topics.chatter.max_messages:=5'])
    try:
        for i in range(20):
            w.chatter.publish(String(data=f'c{i}'))

        def warned():
            return any(s.name.startswith(w.spot_ns) and s.level == s.WARN
                       and 'chatter to base: shed' in s.message
                       for d in w.diagnostics for s in d.status)
        assert _spin_until(w.executor, warned)
        assert w.spot.core._queues[('base', 'chatter')].shed_messages == 15
    finally:
        w.close()


def _link_status(*, limit, connected, rate=1e6):
    return LinkStatus(robot='spot1', max_message_bytes=limit, peers=[PeerLink(
        peer='base', connected=connected, send_rate_bytes_per_s=rate, queued_bytes=0)])


def test_a_forged_link_status_changes_nothing_and_a_genuine_one_is_taken(context, tmp_path):
    w = Wired(context, tmp_path)
    link = w.probe.create_publisher(LinkStatus, f'{w.spot_ns}/link_status', qos.STATUS)
    counters = w.spot.core.counters
    signer = LinkStatusSigner(require_key({'key_file': team_key(tmp_path)}, what=''),
                              epoch=time.time_ns())
    try:
        assert _spin_until(w.executor, lambda: link.get_subscription_count() > 0)

        # Forged by a local DDS participant without the key: no tag, a bad tag (another
        # key's, or made up), all saying the link is down and carries 1000 bytes at most.
        other = LinkStatusSigner(require_key({'key_file': team_key(tmp_path / 'other')},
                                             what=''), epoch=time.time_ns() + 10**12)

        forgeries = []

        def forge():  # one at a time: a status subscription keeps the latest only
            msg = _link_status(limit=1000, connected=False, rate=0.0)
            if len(forgeries) % 2:
                other.sign(msg)
            else:
                msg.epoch, msg.seq = 2**63, 1
            forgeries.append(msg)
            link.publish(msg)
            return (counters['link_status_rejected.missing'] > 0
                    and counters['link_status_rejected.bad'] > 0)
        assert _spin_until(w.executor, forge)
        assert w.spot.core._transport_limit == 0
        assert w.spot.core.health()['connected.base'] == 1.0
        big = 'x' * 5000  # over 1000 bytes serialized: still sent
        w.chatter.publish(String(data=big))
        assert _spin_until(w.executor, lambda: w.got['chatter'] == [big])
        assert counters['local_too_large'] == 0

        def flagged():
            return any(s.name.startswith(w.spot_ns + '/') and s.level == s.WARN
                       and 'link_status_rejected.' in s.message
                       for d in w.diagnostics for s in d.status)
        assert _spin_until(w.executor, flagged)

        # The bridge's genuine status (tagged with the team key, numbered) is taken.
        taken = []

        def genuine():
            msg = _link_status(limit=4096, connected=True)
            signer.sign(msg)
            link.publish(msg)
            taken.append(msg)
            return w.spot.core._transport_limit == 4096
        assert _spin_until(w.executor, genuine)
        w.chatter.publish(String(data=big))  # now above what the transport carries
        w.chatter.publish(String(data='small'))
        assert _spin_until(w.executor, lambda: w.got['chatter'] == [big, 'small'])
        assert counters['local_too_large'] == 1

        # Replayed, the last genuine one (or an older one) is ignored too.
        replayed = counters['link_status_rejected.replayed']
        link.publish(taken[0])
        assert _spin_until(w.executor,
                           lambda: counters['link_status_rejected.replayed'] > replayed)
    finally:
        w.close()
