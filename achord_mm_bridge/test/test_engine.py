"""The bridge protocol end to end over a simulated lossy network, exactly and without sleeps."""

import random

from achord_mm_bridge.engine import SubmitResult
from achord_mm_bridge.framing import Channel
from achord_mm_bridge.peer_link import topic_id_of
from achord_mm_bridge.token_bucket import Allocation
import pytest
from simnet import BottleneckNet, make_mesh, make_pair, SimNet


def _messages(rng: random.Random, count: int, max_size: int) -> list[bytes]:
    return [rng.randbytes(rng.randint(0, max_size)) for _ in range(count)]


def _delivered(engine) -> list[bytes]:
    return [d.data for d in engine.delivered]


def test_messages_arrive_once_over_a_clean_link():
    a, b = make_pair()
    net = SimNet({'a': a, 'b': b})
    msgs = _messages(random.Random(3), 50, 5000)
    for m in msgs:
        assert a.submit('b', 't', m) is SubmitResult.QUEUED
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=30)
    assert sorted(_delivered(b)) == sorted(msgs)
    assert net.run_until(lambda: a.links['b'].queued_bytes == 0, limit_s=5)
    assert a.links['b'].sender.retransmitted == 0


@pytest.mark.parametrize('loss', [0.05, 0.2, 0.4])
def test_every_message_arrives_exactly_once_under_loss(loss):
    seed = int(loss * 1000)
    print('seed', seed)
    a, b = make_pair(rate=2e6)
    net = SimNet({'a': a, 'b': b}, loss=loss, seed=seed)
    msgs = _messages(random.Random(seed), 200, 20000)
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) >= len(msgs), limit_s=120)
    net.run_until(lambda: False, limit_s=2)
    assert sorted(_delivered(b)) == sorted(msgs)
    assert a.counters['messages_acked'] == len(msgs)
    assert a.links['b'].queued_bytes == 0


def _one_burst(chunks: int, **net_args):
    # One message of `chunks` x the segment room sent at once (a segment header in each
    # datagram makes it one datagram more); return the engines, the net and its datagrams.
    a, b = make_pair(path_rate_control=False)  # the whole message in one burst
    net = SimNet({'a': a, 'b': b}, **net_args)
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    a.submit('b', 't', bytes(chunks * a.chunk_bytes))
    out: list = []
    a.poll(net.now, out)
    data = [d for d, _ in out if d[3] & 3 == 0]
    assert len(data) == chunks + 1
    return a, b, net, data


def test_retransmission_repeats_exactly_the_missing_datagram():
    a, b, net, data = _one_burst(19)
    for i, d in enumerate(data):
        if i != 7:
            b.receive(d, net.now)
    net.now += 0.01
    acks: list = []
    b.poll(net.now, acks)
    for d, _ in acks:
        a.receive(d, net.now)
    resent: list = []
    a.poll(net.now, resent)
    assert [d for d, _ in resent] == [data[7]]
    b.receive(data[7], net.now)
    assert len(b.delivered) == 1


def test_a_lost_last_datagram_is_repaired_by_a_tail_probe_well_before_the_rto():
    # The end of a drain: nothing follows the last datagram, so only a probe (or the RTO,
    # 200 ms here and more after a backoff) finds it lost.
    a, b, net, data = _one_burst(3, delay_s=0.002)
    start = net.now
    for d in data[:-1]:  # the last one is lost
        b.receive(d, net.now)
    assert net.run_until(lambda: len(b.delivered) == 1, limit_s=1.0)
    took = net.now - start
    print(f'repaired after {took * 1000:.0f} ms')
    assert a.counters['tail_probes'] == 1 and a.links['b'].sender.timeouts == 0
    assert took < a.links['b'].sender.rto.min_s


def test_cut_link_stops_sending_then_resumes_and_replays_only_unacked():
    a, b = make_pair(rate=1e6)
    net = SimNet({'a': a, 'b': b})
    msgs = _messages(random.Random(5), 100, 10000)
    for m in msgs[:50]:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) == 50, limit_s=30)
    for m in msgs[50:]:
        a.submit('b', 't', m)
    net.step()
    net.step()
    net.cut = True
    assert net.run_until(lambda: not a.links['b'].liveness.connected, limit_s=10)
    sent_while_down = net.sent
    net.run_until(lambda: False, limit_s=20)
    # Only probes while down (each side one per unreachable_probe_s), no data.
    probes = 2 * 20 / a.config.unreachable_probe_s
    assert probes * 0.8 < net.sent - sent_while_down < probes * 1.2
    retx_before = a.links['b'].sender.retransmitted
    inflight = len(a.links['b'].sender.inflight)
    net.cut = False
    assert net.run_until(lambda: len(b.delivered) == 100, limit_s=30)
    assert sorted(_delivered(b)) == sorted(msgs)
    assert a.links['b'].sender.retransmitted - retx_before <= inflight


def test_an_outage_is_not_reported_as_radio_loss():
    # link_status.send_rate is the budget x (1 - loss): counting the timeouts into the
    # silence and the resync after the reconnect as loss would make the Data Reporter
    # drain its backlog slowly right when the link is back.
    a, b = make_pair(rate=1e6)
    net = SimNet({'a': a, 'b': b})
    for _ in range(300):
        a.submit('b', 't', bytes(20000))
    reports = []
    due = [1.0]

    def report():
        if net.now >= due[0]:
            reports.append(a.stats(net.now)[0])
            due[0] += 1.0
        return False
    net.run_until(report, limit_s=2.0)
    net.cut = True
    net.run_until(report, limit_s=8.0)
    assert not reports[-1].connected
    net.cut = False
    assert net.run_until(lambda: report() or len(b.delivered) == 300, limit_s=30)
    assert a.counters['resync_retransmissions'] > 0
    # From the report that found the peer unreachable on (the timeouts before it were into
    # the silence), through the reconnect and the drain: no loss on this clean link.
    down = next(i for i, r in enumerate(reports) if not r.connected)
    assert max(r.loss for r in reports[down:]) < 0.02, [round(r.loss, 3) for r in reports]


def test_receiver_restart_resends_partial_messages_whole():
    a, b = make_pair()
    net = SimNet({'a': a, 'b': b})
    big = random.Random(9).randbytes(200 * a.chunk_bytes)
    a.submit('b', 't', big)
    for _ in range(3):
        net.step()
    assert not b.delivered
    _, b2 = make_pair(epoch_b=2)
    net.engines['b'] = b2
    assert net.run_until(lambda: len(b2.delivered) == 1, limit_s=30)
    assert b2.delivered[0].data == big
    assert a.counters['peer_restarts'] == 1


def test_channel_and_codec_travel_with_the_message():
    a, b = make_pair()
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 'acks', b'x' * 3000, channel=Channel.ACK, codec=2)
    assert net.run_until(lambda: len(b.delivered) == 1, limit_s=5)
    got = b.delivered[0]
    assert (got.channel, got.codec, got.data) == (Channel.ACK, 2, b'x' * 3000)


def test_queue_bound_refuses_and_counts():
    a, _ = make_pair(max_queued_bytes=10000)
    assert a.submit('b', 't', bytes(6000)) is SubmitResult.QUEUED
    assert a.submit('b', 't', bytes(6000)) is SubmitResult.FULL
    assert a.submit('nobody', 't', b'') is SubmitResult.UNKNOWN_PEER
    assert a.counters['submit_full'] == 1


@pytest.mark.parametrize('seed', [1, 2, 3, 4, 5])
def test_exactly_once_under_loss_reordering_and_duplication(seed):
    print('seed', seed)
    rng = random.Random(seed)
    a, b = make_pair(rate=3e6)
    net = SimNet({'a': a, 'b': b}, loss=rng.uniform(0.0, 0.3), jitter_s=0.02,
                 duplicate=0.1, seed=seed)
    msgs = [b'%05d' % i + rng.randbytes(rng.randint(0, 12000)) for i in range(150)]
    for m in msgs:
        a.submit('b', rng.choice(['x', 'y', 'z']), m)
    assert net.run_until(lambda: len(b.delivered) >= len(msgs), limit_s=120)
    net.run_until(lambda: False, limit_s=1)
    assert sorted(_delivered(b)) == sorted(msgs)
    assert b.counters['drop_replayed'] + b.counters['drop_too_old'] > 0


def test_one_robot_serves_two_peers_and_neither_starves():
    engines = make_mesh(['base', 'spot1', 'spot2'], rate=1e6)
    net = SimNet(engines, loss=0.05, seed=8)
    rng = random.Random(8)
    to = {peer: [rng.randbytes(rng.randint(0, 30000)) for _ in range(40)]
          for peer in ('spot1', 'spot2')}
    for peer, msgs in to.items():
        for m in msgs:
            engines['base'].submit(peer, 'map', m)
    engines['spot1'].submit('spot2', 'artifacts', b'direct')
    assert net.run_until(lambda: len(engines['spot1'].delivered) == 40
                         and len(engines['spot2'].delivered) == 41, limit_s=60)
    assert sorted(_delivered(engines['spot1'])) == sorted(to['spot1'])
    got2 = _delivered(engines['spot2'])
    assert sorted(got2) == sorted(to['spot2'] + [b'direct'])
    assert {d.peer for d in engines['spot2'].delivered} == {'base', 'spot1'}


def test_topic_allocations_hold_end_to_end_when_both_topics_saturate():
    allocations = {'map': Allocation(150_000.0, 20_000.0, 1),
                   'artifacts': Allocation(50_000.0, 20_000.0, 0)}
    a, b = make_pair(rate=200_000.0, allocations=allocations, work_conserving=False)
    net = SimNet({'a': a, 'b': b}, seed=4)
    for _ in range(200):
        a.submit('b', 'map', bytes(20_000))
        a.submit('b', 'artifacts', bytes(20_000))
    net.run_until(lambda: False, limit_s=30)
    by_topic = {}
    for d in b.delivered:
        by_topic[d.topic_id] = by_topic.get(d.topic_id, 0) + len(d.data)
    share_map = by_topic[topic_id_of('map')] / sum(by_topic.values())
    assert share_map == pytest.approx(0.75, abs=0.03)


def test_partial_message_survives_an_outage_longer_than_the_reassembly_timeout():
    a, b = make_pair(rate=200_000.0, reassembly_timeout_s=5.0, dead_after_s=1.0,
                     keepalive_s=0.2)
    net = SimNet({'a': a, 'b': b}, seed=12)
    big = random.Random(12).randbytes(400_000)  # two seconds at this rate
    a.submit('b', 't', big)
    assert net.run_until(lambda: b.links['a'].reassembler.partial, limit_s=5)
    net.run_until(lambda: False, limit_s=0.5)
    net.cut = True
    net.run_until(lambda: False, limit_s=20)  # four reassembly timeouts
    net.cut = False
    assert net.run_until(lambda: len(b.delivered) == 1, limit_s=30)
    assert b.delivered[0].data == big
    assert b.counters['drop_partial_timeout'] == 0


def _data_frames(tap, addr):
    # Byte 3 of the header holds the flags; frame type DATA is 0 in the low two bits.
    return sum(1 for to, d in tap if to == addr and d[3] & 0x03 == 0)


def test_silence_pauses_retransmissions_within_an_rto_and_a_probe_resumes():
    a, b = make_pair(rate=1e6)
    net = SimNet({'a': a, 'b': b})
    msgs = _messages(random.Random(7), 200, 5000)
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) >= 20, limit_s=10)
    net.cut = True
    cut_at = net.now
    link = a.links['b']
    assert net.run_until(lambda: link.paused == 'silence', limit_s=5)
    # Paused after about one RTO of silence, long before the peer counts as dead.
    assert net.now - cut_at < 3 * link.sender.rto.rto < a.config.dead_after_s
    assert link.liveness.connected
    net.tap.clear()
    net.run_until(lambda: False, limit_s=1.0)
    assert _data_frames(net.tap, 'b') == 0  # no data, no retransmission: only probes
    probes = sum(1 for to, d in net.tap if to == 'b' and d[3] & 0x03 == 2)
    assert probes >= 0.8 / a.config.unreachable_probe_s
    net.cut = False
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=30)
    assert sorted(_delivered(b)) == sorted(msgs)
    assert a.counters['send_paused_silence'] == 1
    assert a.counters['send_resumed_after_silence'] == 1
    assert not link.paused


def test_a_local_send_error_pauses_at_once_and_the_peer_resumes_it():
    a, b = make_pair(rate=1e6)
    net = SimNet({'a': a, 'b': b})
    msgs = _messages(random.Random(8), 100, 5000)
    for m in msgs:
        a.submit('b', 't', m)
    assert net.run_until(lambda: len(b.delivered) >= 10, limit_s=10)
    a.send_failed('b', 'ENOBUFS', net.now)  # a full buffer says nothing about the link
    assert not a.links['b'].paused
    net.cut = True
    a.send_failed('b', 'ENETUNREACH', net.now)
    assert a.links['b'].paused == 'send_error'
    out: list = []
    a.poll(net.now, out)
    assert _data_frames(out and [(to, d) for d, to in out], 'b') == 0
    assert any(d[3] & 0x03 == 2 for d, _ in out)  # a probe goes out at once
    net.cut = False
    assert net.run_until(lambda: len(b.delivered) == len(msgs), limit_s=30)
    assert sorted(_delivered(b)) == sorted(msgs)
    assert a.counters['send_paused_send_error'] == 1
    assert a.counters['send_resumed_after_send_error'] == 1


def test_robots_sharing_an_unknown_bottleneck_share_it_and_random_loss_costs_no_rate():
    # Three robots, each with a budget of 1 MB/s (its own radio), through one 240 kB/s port
    # into the base, 10 % random loss after the queue. Nobody is told the bottleneck.
    names = ['base', 'r0', 'r1', 'r2']
    engines = make_mesh(names, rate=1e6)
    net = BottleneckNet(engines, bottleneck='base', rate=240e3, loss=0.1, seed=3)
    rng = random.Random(3)
    sent = {r: _messages(rng, 40, 8000) for r in names[1:]}
    for r, msgs in sent.items():
        for m in msgs:
            engines[r].submit('base', 't', m)
    links = [engines[r].links['base'] for r in names[1:]]
    rates = []

    def done():
        if len(rates) < net.now / 0.1:
            rates.append(sum(link.link_bucket.rate for link in links))
        return len(engines['base'].delivered) == 120
    assert net.run_until(done, limit_s=60)
    got = sorted(d.data for d in engines['base'].delivered)
    assert got == sorted(m for msgs in sent.values() for m in msgs)  # exactly once
    middle = rates[len(rates) // 4: 3 * len(rates) // 4]
    mean = sum(middle) / len(middle)
    assert 0.5 * 240e3 < mean < 2.0 * 240e3, mean  # near the bottleneck, not at 3 MB/s
    new = sum(link.sender.sent_datagrams for link in links)
    retx = sum(link.sender.retransmitted for link in links)
    # Retransmissions within 1.5 x loss / (1 - loss) (0.167; the random loss alone costs
    # 0.111): the port's tail drops are few. Before the links paced their learnt rate and
    # cut it on one interval of overload, the three robots' 16 KiB bursts and the round trip
    # a confirmation waited overfilled the queue at the start: 222 tail drops, 0.379.
    assert retx / new < 1.5 * 0.1 / 0.9, (retx, new, net.tail_drops)
    assert net.tail_drops < 0.05 * new, (net.tail_drops, new)
    assert min(link.path.decreases for link in links) > 0


class _ProbeLossNet(SimNet):
    """Drops every PROBE from `robot` before `until`: the one that would open its session."""

    def __init__(self, engines, *, robot: str, until: float) -> None:
        super().__init__(engines)
        self._robot, self._until = robot, until
        self._drop_ids = set()

    def step(self) -> None:
        engines = self.engines
        real_poll = engines[self._robot].poll

        def poll(now, out):
            mark = len(out)
            real_poll(now, out)
            if now < self._until:
                out[mark:] = [(d, a) for d, a in out[mark:] if d[3] & 3 != 2]  # PROBE
        engines[self._robot].poll = poll
        try:
            super().step()
        finally:
            del engines[self._robot].poll


def test_a_lost_session_probe_is_retried_while_the_peer_keeps_talking():
    # b hears a all the time (a streams to it), so b's keepalive never falls due: when b's
    # one session probe towards a is lost, b must still retry it, or whatever b has for a
    # (the reporter's end-to-end Acks) waits until a's stream stops.
    a, b = make_pair(rate=500_000.0)
    net = _ProbeLossNet({'a': a, 'b': b}, robot='b', until=0.3)
    net.max_step_s = 0.005
    delivered_at = None
    end = 6.0
    next_at = 0.0
    while net.now < end:
        if net.now >= next_at:
            a.submit('b', 'telemetry', bytes(2000))
            next_at += 0.02
        if net.now >= 0.5 and b.counters['messages_submitted'] == 0:
            assert b.submit('a', 'acks', bytes(100)) is SubmitResult.QUEUED
        net.step()
        if delivered_at is None and a.delivered:
            delivered_at = net.now
    assert a.links['b'].liveness.connected and b.links['a'].liveness.connected
    assert delivered_at is not None and delivered_at < 1.5, delivered_at
    assert b.counters['probes_sent'] >= 2


def test_the_session_handshake_times_the_round_trip_before_any_data():
    # Without a sample the RTO is the initial 1 s (RFC 6298): a first data datagram lost on a
    # link of a few ms would wait a whole second. The probe the session starts with is timed.
    a, b = make_pair(path_rate_control=False)
    net = SimNet({'a': a, 'b': b}, delay_s=0.002)
    assert net.run_until(lambda: a.links['b'].session_ok, limit_s=5)
    rto = a.links['b'].sender.rto
    assert a.counters['rtt_from_probe'] == 1
    assert rto.srtt == pytest.approx(0.004, abs=0.002) and rto.rto == pytest.approx(0.2)
    a.submit('b', 't', bytes(500))
    out: list = []
    a.poll(net.now, out)
    assert [d for d, _ in out if d[3] & 3 == 0]  # the data datagram: lost (never delivered)
    lost_at = net.now
    assert net.run_until(lambda: len(b.delivered) == 1, limit_s=5)
    assert net.now - lost_at < 0.3


def test_a_peer_whose_probes_were_lost_is_answered_with_a_probe():
    # DATA and ACK frames carry an epoch tag (v6): only a PROBE tells a peer our epoch. b's
    # first probes are lost (its first, and the one it sends on learning a's epoch); a,
    # probing without knowing b's epoch, is answered with b's ACKs (no use to a: their tag
    # is of no epoch a knows) and, since a's probe did not echo b's epoch, with a probe.
    a, b = make_pair()
    net = SimNet({'a': a, 'b': b})
    poll = b.poll
    lost = []

    def lossy_poll(now, out):  # the radio loses b's first two probes
        start = len(out)
        poll(now, out)
        for item in list(out[start:]):
            if item[0][3] & 3 == 2 and len(lost) < 2:
                lost.append(item)
                out.remove(item)
    b.poll = lossy_poll
    a.submit('b', 't', b'hello')  # b has nothing to send: it would not probe to open a session
    assert net.run_until(lambda: b.delivered, limit_s=1)
    assert len(lost) == 2 and a.counters['drop_unknown_epoch'] > 0
    assert a.links['b'].peer_epoch == b.epoch and b.links['a'].peer_epoch == a.epoch


@pytest.mark.parametrize('security', ['hmac', 'aead', 'open'])
def test_a_restarted_peer_takes_a_control_counter_past_2_to_the_32(security):
    # The control counter (ACKs and PROBEs) of a long-lived link runs on across its peer's
    # restarts; the restarted peer has no expected point for it yet, so the first PROBE of
    # a session must carry it whole (with only its low 32 bits, b's expansion near 1 is
    # 2^32 off, the tag fails and the link never comes back).
    kw = {'hmac': {}, 'aead': {'aead': 'chacha20-poly1305'}, 'open': {'key': None}}[security]
    a, b = make_pair(epoch_a=10, epoch_b=20, **kw)
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 't', b'one')
    b.submit('a', 't', b'one')
    assert net.run_until(lambda: a.delivered and b.delivered, limit_s=2)
    # A long uptime: a's control counter towards b is past 2^32 (b saw it all).
    a.links['b'].ctrl_seq += 2**32 + 7
    b.links['a'].control_window.highest += 2**32 + 7
    a.submit('b', 't', b'two')
    assert net.run_until(lambda: len(b.delivered) == 2 and not a.links['b'].queued_bytes,
                         limit_s=2)
    _, b2 = make_pair(epoch_b=30, **kw)  # b restarts
    net.engines['b'] = b2
    a.submit('b', 't', b'three')
    b2.submit('a', 't', b'back')
    assert net.run_until(lambda: b2.delivered and len(a.delivered) == 2, limit_s=10), \
        b2.counters
    assert [d.data for d in b2.delivered] == [b'three']
    assert b2.counters['drop_bad_tag'] == 0


def test_data_without_a_session_is_answered_with_a_probe():
    # b restarts; a's probe teaches b a's epoch, but the probe b answers with is lost, so a
    # still takes b for its earlier start and goes on sending DATA, for which b has no
    # session. b's ACKs cannot tell a its new epoch (their tag is of no epoch a knows): b
    # answers with a probe at once, rather than a waiting for b to seem silent.
    a, b = make_pair(epoch_a=10, epoch_b=20)
    net = SimNet({'a': a, 'b': b})
    a.submit('b', 't', b'one')
    assert net.run_until(lambda: b.delivered and not a.links['b'].queued_bytes, limit_s=2)
    net.run_until(lambda: False, limit_s=1)
    _, b2 = make_pair(epoch_b=30)
    net.engines['b'] = b2
    poll = b2.poll
    lost = []

    def lossy_poll(now, out):  # b2's probes are lost until one that knew a's epoch is
        start = len(out)
        poll(now, out)
        for item in list(out[start:]):
            if item[0][3] & 3 == 2 and not lost:
                out.remove(item)
                if b2.links['a'].peer_epoch is not None:
                    lost.append(item)
    b2.poll = lossy_poll
    restarted_at = net.now
    for _ in range(50):
        a.submit('b', 't', bytes(1000))
    assert net.run_until(lambda: b2.delivered, limit_s=5)
    assert lost and b2.counters['drop_no_session'] > 0
    # (Simulated time: b2's answer reaches a within a round trip of a's DATA; a's own
    # probe, once b seemed silent, came 0.3 s after the restart.)
    assert net.now - restarted_at < 0.2
