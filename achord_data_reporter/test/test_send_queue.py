"""Sender queues: ACKs, adaptive resends, bounds, exact byte accounting."""

import random

from achord_data_reporter.send_queue import Outgoing, QueueBounds, SendQueue, SkipMarker
from hypothesis import given, settings, strategies as st


def _item(seq, size=10, durable=True):
    return Outgoing(seq=seq, payload=bytes(size), raw_size=size, codec=0, stamp=float(seq),
                    durable=durable)


def _fill(q, n, size=10):
    for s in range(1, n + 1):
        q.push(_item(s, size))


def test_fresh_messages_go_in_order_and_wait_for_commit():
    q = SendQueue('base', 't')
    q.push(_item(1))
    q.push(_item(2, durable=False))
    assert q.take_due(0.0, 1.0).seq == 1
    assert q.take_due(0.0, 1.0) is None
    next(iter(i for i in q.items() if i.seq == 2)).durable = True
    assert q.take_due(0.0, 1.0).seq == 2


def test_unacked_message_is_resent_after_timeout_with_backoff_and_rtt_from_single_sends():
    q = SendQueue('base', 't')
    _fill(q, 3)
    assert [q.take_due(0.0, 1.0).seq for _ in range(3)] == [1, 2, 3]
    assert q.take_due(0.9, 1.0) is None
    assert q.take_due(1.0, 1.0).seq == 1  # the probe: no evidence yet that 2 and 3 were lost
    assert q.take_due(1.0, 1.0) is None
    q.ack(0, [(1, 1)], 1.05)  # the probe crossed, so what was sent before it was lost
    assert q.take_due(1.05, 1.0).seq == 2
    assert q.take_due(1.05, 1.0).seq == 3
    assert q.take_due(3.0, 1.0) is None  # backoff: the second copies wait 2 s
    q.ack(0, [(2, 2)], 3.0)
    assert q.take_due(3.05, 1.0).seq == 3  # a probe again: 3 left after 2 in the same tick
    assert q.resends == 4 and q.probes == 2
    q2 = SendQueue('base', 't')
    _fill(q2, 3)
    q2.take_due(0.0, 1.0)
    q2.take_due(0.1, 1.0)
    q2.take_due(0.1, 1.0)
    q2.take_due(1.0, 1.0)
    out = q2.ack(3, [], 1.1)
    assert out.acked == [1, 2, 3] and out.rtt_s is None, \
        'an ACK that covers a resend may answer it, after the ACK of 2 and 3 was lost'
    out = q2.ack(3, [], 1.2)
    assert out.acked == [] and out.rtt_s is None
    q2 = SendQueue('base', 't')
    _fill(q2, 2)
    q2.take_due(0.0, 1.0)
    q2.take_due(0.1, 1.0)
    out = q2.ack(2, [], 0.4)
    assert out.acked == [1, 2] and abs(out.rtt_s - 0.3) < 1e-9
    assert len(q2) == 0 and q2.queued_bytes == 0


def test_timers_and_round_trips_run_from_when_the_transport_is_expected_to_send():
    q = SendQueue('base', 't')
    _fill(q, 2)
    assert q.take_due(0.0, 1.0, queued_s=0.5).seq == 1  # behind 0.5 s of the transport queue
    assert q.take_due(0.0, 1.0, queued_s=0.6).seq == 2
    assert q.take_due(1.49, 1.0) is None, 'timed out while still in the transport queue'
    assert q.take_due(1.5, 1.0).seq == 1
    out = q.ack(0, [(2, 2)], 0.9)
    assert abs(out.rtt_s - 0.3) < 1e-9, 'the round trip excludes the queue ahead of it'


def test_a_silent_peer_gets_one_probe_per_backed_off_timeout_not_the_whole_window():
    q = SendQueue('base', 't')
    _fill(q, 50)
    for _ in range(50):
        q.take_due(0.0, 1.0)
    sent = [item.seq for t in range(1, 200) for item in [q.take_due(t * 0.1, 1.0)] if item]
    # Probes at 1 s (seq 1), 3 s (its 2 s backoff expired: seq 2), 5 s, 7 s, ...
    assert sent == [1, 2, 3, 4, 5, 6, 7, 8, 9, 10] and q.probes == 10
    q.ack(0, [(10, 10)], 20.0)
    again = [q.take_due(20.0, 1.0) for _ in range(60)]
    assert sorted(i.seq for i in again if i) == [s for s in range(1, 51) if s != 10], \
        'the probe came back: everything sent before it is resent'


def test_after_a_reconnect_in_flight_messages_are_timed_from_the_given_start():
    q = SendQueue('base', 't')
    _fill(q, 2)
    assert q.take_due(0.0, 1.0).seq == 1
    assert q.take_due(0.0, 1.0).seq == 2
    assert q.take_due(30.0, 1.0).seq == 1  # one resend during the outage, backoff 2 s next
    q.restart_timers(50.0)  # reconnect at 48 s; the transport needs 2 s for what it holds
    assert q.take_due(50.9, 1.0) is None, 'resent before the transport could send its copy'
    assert q.take_due(51.0, 1.0).seq in (1, 2)
    out = q.ack(2, [], 51.2)
    assert out.acked == [1, 2] and out.rtt_s is None, 'a copy that waited out the outage ' \
        'is no round-trip sample'


def test_selective_ranges_remove_only_what_they_cover():
    q = SendQueue('base', 't')
    _fill(q, 10)
    out = q.ack(2, [(5, 6), (9, 20)], 0.0)
    assert out.acked == [1, 2, 5, 6, 9, 10]
    assert [i.seq for i in q.items()] == [3, 4, 7, 8]


def test_in_flight_is_limited():
    q = SendQueue('base', 't', max_in_flight=2)
    _fill(q, 3)
    assert q.take_due(0, 1).seq == 1 and q.take_due(0, 1).seq == 2
    assert q.take_due(0, 1) is None
    q.ack(1, [], 0.1)
    assert q.take_due(0.1, 1).seq == 3


def test_superseding_keeps_the_newest_n_and_the_receiver_is_told_with_a_skip_marker():
    q = SendQueue('base', 't', bounds=QueueBounds(keep_newest=3))
    for s in range(1, 6):
        q.push(_item(s))
    assert [i.seq for i in q.items()] == [3, 4, 5]
    assert q.shed_superseded == 2 and q.queued_bytes == 30
    assert q.take_due(0, 1) == SkipMarker(2)
    assert q.take_due(0, 1).seq == 3
    q.ack(2, [], 0.1)
    assert q.skip_acked


def test_max_bytes_sheds_oldest_but_keeps_the_newest_message():
    q = SendQueue('base', 't', bounds=QueueBounds(max_bytes=25))
    shed = [q.push(_item(s, 10)) for s in range(1, 4)]
    assert shed == [[], [], [1]] and q.queued_bytes == 20 and q.shed_bound == 1
    big = SendQueue('base', 't', bounds=QueueBounds(max_bytes=5))
    big.push(_item(1, 10))
    assert len(big) == 1


@settings(max_examples=100, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 120))
def test_queued_bytes_is_exactly_the_sum_of_unacked_payloads(seed, n):
    rng = random.Random(seed)
    q = SendQueue('base', 't', bounds=QueueBounds(max_messages=rng.choice([0, 50])))
    acked = set()
    now = 0.0
    for s in range(1, n + 1):
        q.push(_item(s, rng.randint(0, 300)))
        now += 0.01
        q.take_due(now, 0.05)
        if rng.random() < 0.2:
            cum = rng.randint(0, s)
            a = rng.randint(1, s)
            q.ack(cum, [(a, min(s, a + rng.randint(0, 5)))], now)
            acked |= set(range(1, cum + 1))
        assert q.queued_bytes == sum(len(i.payload) for i in q.items())
        assert not acked & {i.seq for i in q.items()}


def test_a_late_ack_of_a_resent_message_is_evidence_only_for_its_first_copy():
    q = SendQueue('base', 't')
    _fill(q, 3)
    assert [q.take_due(0.0, 1.0).seq for _ in range(2)] == [1, 2]  # then the link dies
    assert q.take_due(1.0, 1.0).seq == 1  # the probe
    assert q.take_due(1.2, 1.0).seq == 3  # handed over after the probe
    q.restart_timers(20.0)  # back at 20 s; the transport still holds every copy
    q.ack(1, [], 20.5, rto_s=1.0)  # 19.5 s after the probe: the first copy crossed
    assert q.take_due(22.0, 1.0).seq == 2 and q.probes == 2, \
        'seq 2 taken for lost on the evidence of a copy sent with it'
    assert q.take_due(22.0, 1.0) is None, 'seq 3 taken for lost, sent after that copy'
    q2 = SendQueue('base', 't')
    _fill(q2, 2)
    assert [q2.take_due(0.0, 1.0).seq for _ in range(2)] == [1, 2]
    assert q2.take_due(1.0, 1.0).seq == 1
    q2.ack(1, [], 1.05, rto_s=1.0)  # soon after the probe: the probe crossed, 2 is lost
    assert q2.take_due(1.05, 1.0).seq == 2 and q2.probes == 1
    q3 = SendQueue('base', 't')
    _fill(q3, 2)
    assert [q3.take_due(0.0, 1.0).seq for _ in range(2)] == [1, 2]
    assert q3.take_due(1.0, 1.0, queued_s=0.5).seq == 1  # probe behind 0.5 s of queue
    q3.ack(1, [], 1.2, rto_s=1.0)  # before the probe could leave: the first copy's ACK
    assert q3.spurious_resends == 1
    assert q3.take_due(2.19, 1.0) is None, 'the transport is slow, not lossy: wait again'
    assert q3.take_due(2.2, 1.0).seq == 2 and q3.probes == 2


def test_a_large_message_is_timed_from_when_its_own_bytes_can_have_left():
    q = SendQueue('base', 'map')
    q.push(Outgoing(seq=1, payload=b'x' * 5_000_000, raw_size=5_000_000, codec=0, stamp=0.0,
                    durable=True))
    item = q.take_due(100.0, 1.0, 30.0, queued_s=2.0, rate_bytes_per_s=1_000_000)
    assert item is not None and item.timer_from == 100.0 + 2.0 + 5.0
    # Not resent one timeout after the handover, while it is still on its way.
    assert q.take_due(104.0, 1.0, 30.0) is None
    assert q.take_due(108.1, 1.0, 30.0) is item


def _stream(q, start, stop, *, seq=0, dt=0.025, fresh=True, **kwargs):
    """Offer a fresh message every dt (if fresh) and take what is due; return probe times."""
    probes = []
    steps = int(round((stop - start) / dt))
    for step in range(1, steps + 1):
        now = start + step * dt
        if fresh:
            seq += 1
            q.push(_item(seq, 2048))
        while (item := q.take_due(now, 1.0, 1.02, **kwargs)) is not None:
            if item.sends > 1:
                probes.append(now)
    return probes, seq


def test_probes_back_off_while_fresh_data_crosses_and_no_ack_comes_back():
    # 30 s at 40 Hz, every copy crosses but no ACK comes back (the far bridge sends nothing).
    q = SendQueue('base', 't')
    probes, seq = _stream(q, 0.0, 30.0, silent_max_s=30.0)
    # The fresh data is the probe: an old one goes 1, 3, 7, 15 s after the start, not every s.
    assert len(probes) == 4 and q.probes == 4 and q.silent_holds == 4, probes
    assert all(b - a > 1.9 * (a - p) for p, a, b in zip([0.0] + probes, probes, probes[1:]))
    # Without a bound above the ceiling (the earlier behaviour): a probe every timeout.
    old = SendQueue('base', 't')
    assert len(_stream(old, 0.0, 30.0)[0]) >= 28 and old.silent_holds == 0
    # Once no fresh data goes, the probes are what can find the receiver: the usual pace.
    after, _ = _stream(q, 30.0, 40.0, seq=seq, fresh=False, silent_max_s=30.0)
    assert len(after) >= 9, after


def test_any_ack_brings_the_probes_back_to_the_usual_pace():
    q = SendQueue('base', 't')
    probes, seq = _stream(q, 0.0, 10.0, silent_max_s=30.0)
    assert len(probes) == 3  # 1, 3, 7 s
    q.ack(0, [], 10.0)  # acknowledges nothing new, but the receiver answers
    more, _ = _stream(q, 10.0, 12.0, seq=seq, silent_max_s=30.0)
    assert len(more) == 1 and more[0] < 11.1, more


def test_the_silent_back_off_starts_afresh_after_a_reconnect():
    q = SendQueue('base', 't')
    probes, seq = _stream(q, 0.0, 10.0, silent_max_s=30.0)
    assert len(probes) == 3
    q.restart_timers(10.0)
    more, _ = _stream(q, 10.0, 12.5, seq=seq, silent_max_s=30.0)
    assert len(more) == 1 and more[0] < 11.1, more
