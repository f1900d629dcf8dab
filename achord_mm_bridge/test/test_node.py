"""Two bridge nodes in one process carry Envelopes and Acks end to end over 127.0.0.1."""

import bz2
import os
import socket

from achord_common import qos
from achord_common.link_status_auth import LinkStatusVerifier, Verdict
from achord_common.param_spec import ParameterError
from achord_common.team_key import require_key
from achord_common.testing import spin_until
from achord_mm_bridge.node import BridgeNode, main
from achord_msgs.msg import Ack, Envelope, LinkStatus, SeqRange
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

DEADLINE_S = 30.0


# Where a peer that is never started, or told its port later, is said to be (discard: no
# bridge listens there). Bridges bind port 0 and the tests read back what the kernel gave
# them: a port picked by a test and closed before the node bound it could be taken meanwhile.
NOBODY = 9


def _port_of(node):
    """Return the port a bridge's socket is bound to (bind_port 0: any free port)."""
    return node.transport.address[1]


def _learnt(node, peer, other):
    """Return whether `node` sends to `peer` at `other`'s port (moved by its announcement)."""
    known = node.peers.get(peer)
    return known is not None and known.port == _port_of(other)


def _params(robot, port, peer, peer_port, key_file, **extra):
    values = {'robot_id': robot, 'bind_host': '127.0.0.1', 'bind_port': port,
              'peer_ids': [peer], f'peers.{peer}.host': '127.0.0.1',
              f'peers.{peer}.port': peer_port, 'key_file': str(key_file),
              'announce_period_s': 0.1, 'status_period_s': 0.2,
              'topic_names': ['artifacts'], 'topics.artifacts.data_class': 'mission-critical',
              'topics.artifacts.codec': 'bzip2'}
    values.update(extra)
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.mark.parametrize('security', ['hmac', 'aead'])
def test_envelopes_and_acks_cross_two_bridges(ctx, key_file, security):
    # alpha learns bravo's port from its announcement (both bind any free port).
    a = BridgeNode(context=ctx, namespace='/mmt_a', parameter_overrides=_params(
        'alpha', 0, 'bravo', NOBODY, key_file, datagram_security=security))
    b = BridgeNode(context=ctx, namespace='/mmt_b', parameter_overrides=_params(
        'bravo', 0, 'alpha', _port_of(a), key_file, datagram_security=security))
    assert a.auth.encrypts == (security == 'aead')
    probe = rclpy.create_node('mmt_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    for node in (a, b, probe):
        executor.add_node(node)
    inbox, acks, status, diags = [], [], [], []
    probe.create_subscription(Envelope, '/mmt_b/achord/inbox', inbox.append, qos.TRANSPORT)
    probe.create_subscription(Ack, '/mmt_a/achord/ack_in', acks.append, qos.TRANSPORT)
    probe.create_subscription(LinkStatus, '/mmt_a/link_status', status.append, qos.STATUS)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, qos.STATUS)
    outbox = probe.create_publisher(Envelope, '/mmt_a/achord/outbox', qos.TRANSPORT)
    ack_out = probe.create_publisher(Ack, '/mmt_b/achord/ack_out', qos.TRANSPORT)
    try:
        assert spin_until(executor, lambda: outbox.get_subscription_count() > 0
                          and ack_out.get_subscription_count() > 0 and _learnt(a, 'bravo', b))
        big = bytes(300_000)
        sent = [Envelope(source='alpha', destination='bravo', topic='artifacts',
                         type_name='std_msgs/msg/String', data_class=2, seq=i, codec=0,
                         raw_size=len(big), payload=big if i == 1 else b'x%d' % i)
                for i in range(1, 21)]
        precompressed = bz2.compress(b'y' * 5000)
        sent.append(Envelope(source='alpha', destination='bravo', topic='map',
                             type_name='std_msgs/msg/String', data_class=1, seq=1, codec=1,
                             raw_size=5000, payload=precompressed))
        for env in sent:
            outbox.publish(env)
        outbox.publish(Envelope(source='alpha', destination='charlie', topic='artifacts'))
        # A name the v5 name header cannot carry (over 4096 bytes): a counted drop, not a crash.
        outbox.publish(Envelope(source='alpha', destination='bravo', topic='artifacts',
                                type_name='x' * 5000, data_class=2, seq=99, raw_size=1,
                                payload=b'z'))
        ack_out.publish(Ack(source='bravo', destination='alpha', topic='artifacts',
                            cumulative=20, ranges=[SeqRange(first=22, last=25)]))
        assert spin_until(executor, lambda: len(inbox) >= len(sent) and acks)
        got = sorted((e.topic, e.seq, bytes(e.payload), e.codec) for e in inbox)
        assert got == sorted((e.topic, e.seq, bytes(e.payload), e.codec) for e in sent)
        assert acks[0].cumulative == 20 and acks[0].ranges[0].last == 25
        assert spin_until(executor, lambda: len(status) >= 3 and any(
            p.connected and p.peer == 'bravo' for s in status for p in s.peers))
        # The reporter learns from it what the bridge carries (larger ones are withheld).
        assert status[-1].max_message_bytes == a.carries_up_to_bytes > 0
        # Every status is numbered and tagged with the team key: what a reporter takes.
        verifier = LinkStatusVerifier(require_key({'key_file': str(key_file)}, what=''))
        assert [verifier.check(s) for s in status] == [Verdict.VALID] * len(status)
        # Consecutive from the first one heard: the probe's subscription may match after the
        # bridge published its first statuses (a volatile topic keeps none for it).
        seqs = [s.seq for s in status]
        assert seqs[0] >= 1 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        assert {s.epoch for s in status} == {a.config.engine.epoch}
        forged = status[-1]
        forged.max_message_bytes = 1000
        forged.seq += 1
        assert verifier.check(forged) is Verdict.BAD
        assert a.counters['drop_unknown_destination'] == 1
        assert a.counters['drop_bad_names'] == 1
        _, counters = a.transport.stats()
        assert spin_until(executor, lambda: any(
            kv.key == 'drop_unknown_destination' and kv.value == '1'
            for d in diags for s in d.status for kv in s.values))
        assert counters['messages_submitted'] == len(sent)
        # The port the kernel picked (bind_port 0) is reported.
        assert spin_until(executor, lambda: any(
            kv.key == 'address' and kv.value == f'127.0.0.1:{_port_of(a)}'
            for d in diags for s in d.status if s.hardware_id == 'alpha' for kv in s.values))
        # Loopback carries the largest size: path MTU discovery raised the link to it.
        assert a.transport.path_mtu_discovery
        assert spin_until(executor, lambda: any(
            kv.key == 'peer.bravo.datagram_bytes' and kv.value == '1472'
            for d in diags for s in d.status if s.hardware_id == 'alpha' for kv in s.values))
    finally:
        for node in (a, b, probe):
            executor.remove_node(node)
            node.destroy_node()


def test_announced_peer_is_found_without_static_config(ctx, key_file):
    a_params = [p for p in _params('annalpha', 0, 'annbravo', NOBODY, key_file)
                if not p.name.startswith(('peer_ids', 'peers.'))]
    a = BridgeNode(context=ctx, namespace='/mmt_ann_a', parameter_overrides=a_params)
    b = BridgeNode(context=ctx, namespace='/mmt_ann_b', parameter_overrides=_params(
        'annbravo', 0, 'annalpha', _port_of(a), key_file))
    probe = rclpy.create_node('mmt_ann_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    for node in (a, b, probe):
        executor.add_node(node)
    inbox = []
    probe.create_subscription(Envelope, '/mmt_ann_b/achord/inbox', inbox.append, qos.TRANSPORT)
    outbox = probe.create_publisher(Envelope, '/mmt_ann_a/achord/outbox', qos.TRANSPORT)
    try:
        assert spin_until(executor, lambda: a.peers.get('annbravo') is not None)
        assert a.peers.get('annbravo').port == _port_of(b) and a.counters['peers_added'] == 1
        assert spin_until(executor, lambda: outbox.get_subscription_count() > 0)
        outbox.publish(Envelope(source='annalpha', destination='annbravo', topic='t', seq=7))
        assert spin_until(executor, lambda: inbox)
        assert inbox[0].seq == 7
    finally:
        for node in (a, b, probe):
            executor.remove_node(node)
            node.destroy_node()


def test_middle_bridge_relays_envelopes_and_acks(ctx, key_file):
    # Each binds any free port; a port not known yet (NOBODY) the peer's announcement gives.
    # The ends do not take each other as direct peers from their announcements.
    def params(robot, direct, far):
        values = {'robot_id': robot, 'bind_host': '127.0.0.1', 'bind_port': 0,
                  'key_file': str(key_file), 'announce_period_s': 0.1,
                  'accept_announced_peers': far is None,
                  'peer_ids': [name for name, _ in direct] + ([far] if far else [])}
        for name, peer_port in direct:
            values[f'peers.{name}.host'] = '127.0.0.1'
            values[f'peers.{name}.port'] = peer_port
        if far:
            values[f'peers.{far}.via'] = direct[0][0]
        return [Parameter(k, value=v) for k, v in values.items()]

    a = BridgeNode(context=ctx, namespace='/mmt_r_a',
                   parameter_overrides=params('ralpha', [('rbravo', NOBODY)], 'rcharlie'))
    b = BridgeNode(context=ctx, namespace='/mmt_r_b', parameter_overrides=params(
        'rbravo', [('ralpha', _port_of(a)), ('rcharlie', NOBODY)], None))
    c = BridgeNode(context=ctx, namespace='/mmt_r_c', parameter_overrides=params(
        'rcharlie', [('rbravo', _port_of(b))], 'ralpha'))
    probe = rclpy.create_node('mmt_r_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    for node in (a, b, c, probe):
        executor.add_node(node)
    inbox, acks = [], []
    probe.create_subscription(Envelope, '/mmt_r_c/achord/inbox', inbox.append, qos.TRANSPORT)
    probe.create_subscription(Ack, '/mmt_r_a/achord/ack_in', acks.append, qos.TRANSPORT)
    outbox = probe.create_publisher(Envelope, '/mmt_r_a/achord/outbox', qos.TRANSPORT)
    ack_out = probe.create_publisher(Ack, '/mmt_r_c/achord/ack_out', qos.TRANSPORT)
    try:
        assert spin_until(executor, lambda: outbox.get_subscription_count() > 0
                          and ack_out.get_subscription_count() > 0
                          and _learnt(a, 'rbravo', b) and _learnt(b, 'rcharlie', c))
        for seq in range(1, 11):
            outbox.publish(Envelope(source='ralpha', destination='rcharlie', topic='t',
                                    seq=seq, payload=bytes(5000)))
        ack_out.publish(Ack(source='rcharlie', destination='ralpha', topic='t', cumulative=10))
        assert spin_until(executor, lambda: len(inbox) == 10 and acks)
        assert sorted(e.seq for e in inbox) == list(range(1, 11))
        assert acks[0].cumulative == 10
        assert b.counters['relayed_envelope'] == 10 and b.counters['relayed_ack'] == 1
        assert a.counters['sent_envelope'] == 10
    finally:
        for node in (a, b, c, probe):
            executor.remove_node(node)
            node.destroy_node()


def test_wrong_parameter_stops_the_node_naming_it(ctx, key_file):
    with pytest.raises(ParameterError, match=r"peers\.bravo\.port"):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', 70000, key_file))
    with pytest.raises(ParameterError, match='keepalive_s'):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', 1, key_file, keepalive_s=5.0))
    with pytest.raises(ParameterError, match='key_file'):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', 1, key_file.parent / 'missing'))
    with pytest.raises(ParameterError, match=r'peers\.bravo\.via'):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', 1, key_file, **{'peers.bravo.via': 'nobody'}))
    with pytest.raises(ParameterError, match='robot_id'):
        BridgeNode(context=ctx, parameter_overrides=_params('', 0, 'bravo', 1, key_file))
    with pytest.raises(ParameterError, match="'datagram_security' = 'aead' needs key_file"):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', 1, '', allow_unauthenticated=True,
            datagram_security='aead'))


@pytest.mark.parametrize('listed, message', [
    ({'peer_ids': ['bravo', 'bravo']}, "'peer_ids' = \\['bravo', 'bravo'\\] lists a peer twice"),
    ({'topic_names': ['artifacts', 'artifacts']},
     "'topic_names' = \\['artifacts', 'artifacts'\\] lists a topic twice"),
])
def test_a_peer_or_topic_listed_twice_stops_the_node_naming_the_list(ctx, key_file, listed,
                                                                     message):
    # Each entry's parameters were declared twice: rclpy's ParameterAlreadyDeclaredException.
    with pytest.raises(ParameterError, match=message):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', NOBODY, key_file, **listed))


def test_an_address_the_node_cannot_use_stops_it_naming_the_parameter(ctx, key_file):
    # Named 'bind_port' for an address this host does not have, and no parameter (only
    # 'a peer host does not resolve') for a peer's host name.
    with pytest.raises(ParameterError, match="'bind_host' = '192.0.2.1': cannot bind"):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', NOBODY, key_file, bind_host='192.0.2.1'))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(('127.0.0.1', 0))
        port = taken.getsockname()[1]
        with pytest.raises(ParameterError, match=f"'bind_port' = {port}: cannot bind"):
            BridgeNode(context=ctx, parameter_overrides=_params(
                'alpha', port, 'bravo', NOBODY, key_file))
    with pytest.raises(ParameterError, match="'peers.bravo.host' = 'no-such-host.invalid' "
                                             'does not resolve'):
        BridgeNode(context=ctx, parameter_overrides=_params(
            'alpha', 0, 'bravo', NOBODY, key_file,
            **{'peers.bravo.host': 'no-such-host.invalid'}))


def test_entry_point_exits_2_on_a_bad_parameter(capsys):
    # Any free port, but bind_host 0.0.0.0 announces nothing: no peer could learn it.
    code = main(['--ros-args', '-p', 'robot_id:=alpha', '-p', 'bind_port:=0'])
    assert code == 2
    assert "parameter 'bind_port' = 0 (any free port) needs announcements" in \
        capsys.readouterr().err


def test_a_bridge_without_a_key_refuses_to_start_unless_allowed(ctx, capsys):
    code = main(['--ros-args', '-p', 'robot_id:=alpha', '-p', 'bind_host:=127.0.0.1',
                 '-p', 'bind_port:=0'])
    assert code == 2
    assert "parameter 'key_file' is not set" in capsys.readouterr().err
    node = BridgeNode(context=ctx, parameter_overrides=_params(
        'alpha', 0, 'bravo', NOBODY, '', allow_unauthenticated=True))
    try:
        assert not node.auth.enabled
        arrays = []
        probe = rclpy.create_node('mmt_open_probe', context=ctx)
        probe.create_subscription(DiagnosticArray, '/diagnostics', arrays.append, qos.STATUS)
        executor = SingleThreadedExecutor(context=ctx)
        for n in (node, probe):
            executor.add_node(n)
        assert spin_until(executor, lambda: any(
            s.level == DiagnosticStatus.WARN and 'NOT authenticated' in s.message
            for a in arrays for s in a.status if 'mm_bridge' in s.name), DEADLINE_S)
        probe.destroy_node()
    finally:
        node.destroy_node()


def _level(diags, name):
    """Return (level, message) of the newest status named `name`, or None."""
    for array in reversed(diags):
        for status in array.status:
            if status.name == name:
                return int.from_bytes(status.level, 'little'), status.message
    return None


def test_a_flood_of_rejected_datagrams_raises_the_level_and_it_clears_when_quiet(
        ctx, key_file, tmp_path):
    """A flood once left the bridge at OK: rejected datagrams now raise WARN, bad tags ERROR."""
    quiet = {'diagnostics.quiet_s': 1.5}
    a = BridgeNode(context=ctx, namespace='/mmt_fl_a', parameter_overrides=_params(
        'flalpha', 0, 'flbravo', NOBODY, key_file, **quiet))
    b = BridgeNode(context=ctx, namespace='/mmt_fl_b', parameter_overrides=_params(
        'flbravo', 0, 'flalpha', _port_of(a), key_file, **quiet))
    pb = _port_of(b)
    probe = rclpy.create_node('mmt_fl_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    for node in (a, b, probe):
        executor.add_node(node)
    diags = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, qos.STATUS)
    name = '/mmt_fl_b/mm_bridge'
    mallory = None
    try:
        assert spin_until(executor, lambda: _learnt(a, 'flbravo', b)
                          and (_level(diags, name) or (9,))[0] == 0), _level(diags, name)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as flood:
            for i in range(20_000):
                flood.sendto(b'too short %d' % i, ('127.0.0.1', pb))  # < 16 bytes
        assert spin_until(executor, lambda: b.transport.stats()[1]['drop_truncated'] > 1000)
        diags.clear()
        assert spin_until(executor, lambda: (_level(diags, name) or (0,))[0] == 1)
        assert 'drop_truncated' in _level(diags, name)[1]
        assert spin_until(executor, lambda: (_level(diags, name) or (9,))[0] == 0)  # quiet
        # Someone with the wrong key, claiming to be flalpha: bad tags are an ERROR.
        wrong = tmp_path / 'wrong_key'
        wrong.write_text('cd' * 32)
        # Any free port for it too, but its first announcement is an hour away: flbravo
        # keeps sending to flalpha, mallory only sends.
        mallory = BridgeNode(context=ctx, namespace='/mmt_fl_m', parameter_overrides=_params(
            'flalpha', 0, 'flbravo', pb, wrong, **quiet, announce_period_s=3600.0))
        executor.add_node(mallory)
        assert spin_until(executor, lambda: (_level(diags, name) or (0,))[0] == 2)
        assert 'bad tag' in _level(diags, name)[1]
        executor.remove_node(mallory)
        mallory.destroy_node()
        mallory = None
        diags.clear()
        assert spin_until(executor, lambda: (_level(diags, name) or (9,))[0] == 0), \
            _level(diags, name)
    finally:
        for node in (a, b, probe) + ((mallory,) if mallory else ()):
            executor.remove_node(node)
            node.destroy_node()


def test_a_link_budget_changes_at_run_time_through_the_parameter_service(ctx, key_file):
    # What `ros2 param set /mmt_tune/mm_bridge peers.bravo.rate_bytes_per_s 100000` does.
    from rclpy.parameter_client import AsyncParameterClient
    node = BridgeNode(context=ctx, namespace='/mmt_tune', parameter_overrides=_params(
        'alpha', 0, 'bravo', NOBODY, key_file,
        **{'topics.artifacts.rate_bytes_per_s': 50000.0}))
    probe = rclpy.create_node('mmt_tune_probe', context=ctx)
    budgets = []
    probe.create_subscription(
        LinkStatus, '/mmt_tune/link_status',
        lambda m: budgets.extend(p.budget_bytes_per_s for p in m.peers if p.peer == 'bravo'),
        qos.STATUS)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(probe)
    client = AsyncParameterClient(probe, '/mmt_tune/mm_bridge')
    try:
        assert spin_until(executor, lambda: client.services_are_ready() and budgets)
        assert budgets[-1] == 2.5e6

        def set_budget(value):
            future = client.set_parameters([Parameter('peers.bravo.rate_bytes_per_s',
                                                      value=value)])
            assert spin_until(executor, future.done)
            return future.result().results[0]
        result = set_budget(100000.0)
        assert result.successful, result.reason
        assert spin_until(executor, lambda: budgets[-1] == 100000.0)
        assert node.transport.engine.links['bravo'].budget == 100000.0
        # Below the topics' allocations: refused with the start-up message, nothing changes.
        result = set_budget(10000.0)
        assert not result.successful
        assert "'peers.bravo.rate_bytes_per_s'" in result.reason
        assert node.get_parameter('peers.bravo.rate_bytes_per_s').value == 100000.0
        assert node.transport.engine.links['bravo'].budget == 100000.0
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_a_topic_share_changes_at_run_time_through_the_parameter_service(ctx, key_file):
    # What `ros2 param set /mmt_share/mm_bridge topics.artifacts.rate_bytes_per_s 80000` does.
    from rclpy.parameter_client import AsyncParameterClient
    node = BridgeNode(context=ctx, namespace='/mmt_share', parameter_overrides=_params(
        'alpha', 0, 'bravo', NOBODY, key_file,
        **{'topics.artifacts.rate_bytes_per_s': 50000.0,
           'peers.bravo.rate_bytes_per_s': 100000.0}))
    probe = rclpy.create_node('mmt_share_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(probe)
    client = AsyncParameterClient(probe, '/mmt_share/mm_bridge')

    def share():
        # Configured share: what the bucket gets at the full budget (the path rate scales it).
        link = node.transport.engine.links['bravo']
        scale = link.link_bucket.rate / link.budget
        return round(link.scheduler.buckets['artifacts'].rate / scale, 6)

    def set_share(value):
        future = client.set_parameters([Parameter('topics.artifacts.rate_bytes_per_s',
                                                  value=value)])
        assert spin_until(executor, future.done)
        return future.result().results[0]
    try:
        assert spin_until(executor, client.services_are_ready)
        assert share() == 50000.0
        result = set_share(80000.0)
        assert result.successful, result.reason
        assert share() == 80000.0
        # Above the link budget: refused with the start-up message, nothing changes.
        result = set_share(150000.0)
        assert not result.successful and "'peers.bravo.rate_bytes_per_s'" in result.reason
        assert share() == 80000.0
        assert node.get_parameter('topics.artifacts.rate_bytes_per_s').value == 80000.0
        # 0: unallocated, only the link limits it.
        assert set_share(0.0).successful
        assert 'artifacts' not in node.transport.engine.links['bravo'].scheduler.buckets
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_link_status_goes_out_early_when_a_link_comes_up_and_its_rate_grows(ctx, key_file):
    # The periodic report is a minute away: the reporter must still hear at once that the
    # peer is reachable and, while the link's start-up grows the rate, that it may send more.
    slow = {'status_period_s': 60.0, 'status_min_interval_s': 0.05}
    a = BridgeNode(context=ctx, namespace='/mmt_early_a', parameter_overrides=_params(
        'alpha', 0, 'bravo', NOBODY, key_file, **slow))
    b = BridgeNode(context=ctx, namespace='/mmt_early_b', parameter_overrides=_params(
        'bravo', 0, 'alpha', _port_of(a), key_file, **slow))
    probe = rclpy.create_node('mmt_early_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    for node in (a, b, probe):
        executor.add_node(node)
    views = []
    probe.create_subscription(
        LinkStatus, '/mmt_early_a/link_status',
        lambda m: views.extend((p.connected, p.send_rate_bytes_per_s) for p in m.peers),
        qos.STATUS)
    outbox = probe.create_publisher(Envelope, '/mmt_early_a/achord/outbox', qos.TRANSPORT)
    try:
        assert spin_until(executor, lambda: any(up for up, _ in views)
                          and outbox.get_subscription_count() > 0), views
        first_up = next(rate for up, rate in views if up)
        assert first_up > 0
        for i in range(1, 41):  # random: bzip2 (this topic's codec) leaves them as they are
            outbox.publish(Envelope(source='alpha', destination='bravo', topic='artifacts',
                                    type_name='std_msgs/msg/String', data_class=2, seq=i,
                                    codec=0, raw_size=20000, payload=os.urandom(20000)))
        assert spin_until(executor, lambda: any(up and rate >= 2 * first_up
                                                for up, rate in views)), views
        assert a.counters['link_status_early'] >= 2
    finally:
        executor.shutdown()
        for node in (a, b, probe):
            node.destroy_node()
