"""Selective repeat: SACK bookkeeping, exact retransmission choice, RFC 6298 timers, liveness."""

from collections import deque
import math
import random

from achord_mm_bridge.arq import ArqReceiver, ArqSender, Liveness, RtoEstimator, TLP_MIN_S
from achord_mm_bridge.auth import Verdict
from hypothesis import given, settings, strategies as st
import pytest


def test_rto_follows_rfc6298():
    rto = RtoEstimator(initial_s=1.0, min_s=0.2, max_s=60.0)
    assert rto.rto == 1.0
    rto.sample(0.1)
    assert rto.srtt == 0.1 and rto.rttvar == 0.05 and rto.rto == pytest.approx(0.3)
    rto.sample(0.2)
    assert rto.rttvar == pytest.approx(0.75 * 0.05 + 0.25 * 0.1)
    assert rto.srtt == pytest.approx(0.875 * 0.1 + 0.125 * 0.2)
    before = rto.rto
    rto.backoff()
    rto.backoff()
    assert rto.rto == pytest.approx(4 * before)
    rto.clear_backoff()
    assert rto.rto == pytest.approx(before)
    rto.sample(0.0001)
    assert rto.rto >= 0.2


def _sender(window=64):
    return ArqSender(window=window, rto=RtoEstimator(initial_s=1.0, min_s=0.2))


def _send(sender, n, now=0.0):
    seqs = []
    for _ in range(n):
        seq = sender.allocate()
        sender.sent(seq, b'd%d' % seq, 10, None, now)
        seqs.append(seq)
    return seqs


def test_window_limits_new_datagrams():
    sender = _sender(window=4)
    _send(sender, 4)
    assert sender.room == 0
    sender.on_ack(2, 0, 0.1)
    assert sender.room == 1


def test_selective_ack_removes_exactly_the_reported_datagrams():
    sender = _sender()
    _send(sender, 10)
    # cum 3: seqs 1,2 arrived; bits: 5 (bit 1) and 7 (bit 3) arrived.
    newly = sender.on_ack(3, 0b1010, 0.05)
    assert sorted(f.datagram for f in newly) == [b'd1', b'd2', b'd5', b'd7']
    assert sorted(sender.inflight) == [3, 4, 6, 8, 9, 10]
    assert sender.on_ack(3, 0b1010, 0.06) == []
    assert sender.rto.srtt == pytest.approx(0.05)


def _drain(sender, now):
    got = []
    while (f := sender.pop_retransmission(now)) is not None:
        got.append(f.datagram)
    return got


def test_a_hole_below_an_acknowledged_datagram_is_retransmitted_once():
    # Sent together, in seq order: 5 arriving says 1-4 were lost (the path never reordered).
    sender = _sender()
    _send(sender, 10)
    sender.on_ack(1, 0b1000, 0.05)
    assert _drain(sender, 0.05) == [b'd1', b'd2', b'd3', b'd4']
    sender.on_ack(1, 0b1000, 0.06)
    assert _drain(sender, 0.06) == []
    # Sent after 5, not yet acknowledged: in flight, not lost.
    assert sorted(sender.inflight) == [1, 2, 3, 4, 6, 7, 8, 9, 10]


def test_a_lost_retransmission_is_found_by_the_next_acknowledged_send():
    # Counting later arrivals cannot see a retransmission lost again; time can: anything
    # sent after the copy and acknowledged says the copy is lost, long before the RTO.
    sender = _sender()
    _send(sender, 2, now=0.0)
    sender.on_ack(1, 0b1, 0.01)  # 2 arrived, 1 lost
    assert _drain(sender, 0.01) == [b'd1']
    _send(sender, 1, now=0.02)  # seq 3, after the copy of 1
    sender.on_ack(1, 0b11, 0.03)  # 3 arrived, the copy of 1 did not
    assert _drain(sender, 0.03) == [b'd1']
    assert sender.timeouts == 0 and sender.retransmitted == 2


def test_once_the_path_reorders_a_trailing_datagram_gets_a_window():
    sender = _sender()
    _send(sender, 2, now=0.0)
    sender.on_ack(3, 0, 0.02)  # min RTT 20 ms
    _send(sender, 2, now=1.0)  # 3, 4
    sender.on_ack(3, 0b1, 1.02)  # 4 arrived first: 3 taken as lost, sent again at once
    assert _drain(sender, 1.02) == [b'd3']
    sender.on_ack(5, 0, 1.021)  # 3's original arrives 1 ms after its copy: spurious
    assert sender.spurious == 1 and sender.reo_wnd == pytest.approx(0.005)
    _send(sender, 2, now=2.0)  # 5, 6
    sender.on_ack(5, 0b1, 2.02)  # 6 arrived: 5 may be late by up to the window
    assert _drain(sender, 2.02) == []
    assert sender.next_timeout() == pytest.approx(2.0 + 0.02 + 0.005)
    sender.check_timeouts(2.024)
    assert _drain(sender, 2.024) == []
    sender.check_timeouts(2.026)  # the reorder timer: now it is lost
    assert _drain(sender, 2.026) == [b'd5']
    assert sender.timeouts == 0


def test_timeout_backs_off_until_a_first_transmission_is_acknowledged():
    sender = _sender()
    _send(sender, 3, now=0.0)
    assert sender.check_timeouts(0.5) == 0
    assert sender.check_timeouts(1.0) == 3
    assert sender.rto.rto == 1.0  # the first expiry after a sample (none yet): no backoff
    for _ in range(3):
        sender.pop_retransmission(1.0)
    assert sender.check_timeouts(2.0) == 3
    assert sender.rto.rto == 2.0  # no valid round trip since the last expiry: back off
    for _ in range(3):
        sender.pop_retransmission(2.0)
    # The peer answers, but only for retransmissions: that says nothing about the round trip,
    # and a timeout that backed off once already stays where it is while the peer answers.
    sender.on_ack(2, 0, 2.5)
    assert sender.rtt_sample is None
    assert sender.check_timeouts(4.0) == 2
    assert sender.rto.rto == 2.0
    # A first transmission's ACK is a valid sample and clears the backoff.
    _send(sender, 1, now=8.0)
    sender.on_ack(5, 0, 8.1)
    assert sender.rtt_sample == pytest.approx(0.1) and sender.rto.backoffs == 0


def test_an_rto_below_the_real_round_trip_does_not_lock():
    # Measured while the queue was empty: 20 ms. Then the queue fills: every datagram takes
    # 300 ms, so every one expires (RTO 200 ms) before its ACK, and each ACK comes for a
    # retransmitted datagram: without a valid sample the RTO must still grow past 300 ms.
    sender = _sender(window=100000)
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.02)
    assert sender.rto.rto == pytest.approx(0.2)
    now, rtt, first_retx = 0.0, 0.3, None
    sent_at: dict[int, float] = {}
    while now < 10.0:
        now = round(now + 0.01, 6)
        for seq in _send(sender, 1, now):
            sent_at[seq] = now
        sender.check_timeouts(now)
        while sender.pop_retransmission(now) is not None:
            first_retx = first_retx if first_retx is not None else now
        arrived = [s for s, t in sent_at.items() if t + rtt <= now]  # the originals arrive
        if arrived:
            sender.on_ack(max(arrived) + 1, 0, now)
            for s in arrived:
                del sent_at[s]
    assert first_retx is not None  # the lock happened: the queue outgrew the RTO
    assert sender.rto.srtt > 0.25 and sender.rto.rto > rtt
    # After the correction, new datagrams are no longer retransmitted.
    retx = sender.retransmitted
    sent = sender.sent_datagrams
    for _ in range(200):
        now = round(now + 0.01, 6)
        for seq in _send(sender, 1, now):
            sent_at[seq] = now
        sender.check_timeouts(now)
        while sender.pop_retransmission(now) is not None:
            pass
        arrived = [s for s, t in sent_at.items() if t + rtt <= now]
        if arrived:
            sender.on_ack(max(arrived) + 1, 0, now)
            for s in arrived:
                del sent_at[s]
    assert sender.retransmitted - retx == 0, (sender.retransmitted - retx,
                                              sender.sent_datagrams - sent)


def test_an_ack_faster_than_any_round_trip_marks_the_retransmission_spurious():
    sender = _sender()
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.1)  # min RTT 100 ms
    _send(sender, 1, now=1.0)  # seq 2
    sender.check_timeouts(1.3)
    sender.pop_retransmission(1.3)
    sender.on_ack(3, 0, 1.35)  # 50 ms after the copy: the original's ACK
    assert sender.spurious == 1
    assert sender.rtt_sample == pytest.approx(0.35)


def test_the_reported_ack_delay_is_taken_off_the_rtt_and_added_to_the_timeout():
    sender = _sender()
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.045, ack_delay=0.025)  # the peer held it 25 ms
    assert sender.rtt_sample == pytest.approx(0.020)
    rto = sender.rto
    assert rto.srtt == pytest.approx(0.020) and rto.min_rtt == pytest.approx(0.020)
    assert rto.ack_delay == pytest.approx(0.025)
    big = RtoEstimator(initial_s=1.0, min_s=0.001)
    big.sample(0.045, 0.025)
    assert big.rto == pytest.approx(0.020 + 4 * 0.010 + 0.025)
    # The peak decays: a run of immediate ACKs brings the timeout back to the path's.
    for _ in range(40):
        big.sample(0.020, 0.0)
    assert big.ack_delay < 0.001
    # A delay longer than the whole sample (a clock step, a confused peer) leaves 0, not less.
    assert big.sample(0.010, 0.5) == 0.0


def test_an_acks_reported_delay_counts_when_judging_a_retransmission_spurious():
    sender = _sender()
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.1)  # min RTT 100 ms
    _send(sender, 1, now=1.0)  # seq 2
    sender.check_timeouts(1.3)
    sender.pop_retransmission(1.3)
    # 150 ms after the copy, but the peer says it held the ACK 80 ms: only 70 ms of path.
    sender.on_ack(3, 0, 1.45, ack_delay=0.08)
    assert sender.spurious == 1
    assert sender.rtt_sample == pytest.approx(0.45 - 0.08)


def test_a_quick_ack_of_a_retransmission_known_lost_is_a_round_trip_not_a_spurious_one():
    # Every round trip so far was measured behind a full queue (300 ms). Seq 2 was dropped
    # by the queue and 3, 4, 5 behind it arrived: 2 is known lost. Its copy goes out late (the
    # link was slowed) once the queue has drained, and is acknowledged 10 ms after. Taken for
    # the original's ACK it gave a round trip of a second, longer than any queue, and the
    # timeout grew on it (the star lab's robots had round trips of 1-10 s over a 0.33 s queue).
    sender = _sender()
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.3)
    _send(sender, 4, now=1.0)
    sender.on_ack(2, 0b111, 1.3)
    assert sender.pop_retransmission(2.0).datagram == b'd2'
    sender.on_ack(6, 0, 2.01)
    assert sender.spurious == 0
    assert sender.rtt_sample == pytest.approx(0.01)
    assert sender.rto.min_rtt == pytest.approx(0.01)


def test_an_ack_after_two_copies_of_one_not_known_lost_is_no_round_trip():
    # Which of the three transmissions an ACK answered is unknown: no sample, not spurious.
    sender = _sender()
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.1)
    _send(sender, 1, now=1.0)  # seq 2
    sender.check_timeouts(1.4)
    sender.pop_retransmission(1.4)
    sender.check_timeouts(2.4)
    sender.pop_retransmission(2.4)
    sender.on_ack(3, 0, 2.45)
    assert sender.spurious == 0
    assert sender.rtt_sample is None


def test_after_an_outage_no_round_trip_holds_it_and_the_resync_gives_round_trips():
    sender = _sender()
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.01)  # a 10 ms path
    _send(sender, 3, now=1.0)  # seqs 2-4: 2 arrives, its ACK dies in the cut; 3, 4 are lost
    sender.reset_timers(6.0)  # the peer is heard again 5 s later
    sender.on_ack(3, 0, 6.01)  # its first ACK after the outage has 2
    assert sender.rtt_sample is None  # not 5 s
    assert sender.requeue_unacked(6.01) == 2
    assert sender.pop_retransmission(6.02).datagram == b'd3'
    sender.on_ack(4, 0, 6.03)  # the resync copy answers for itself: a round trip
    assert sender.rtt_sample == pytest.approx(0.01)
    assert sender.rto.srtt < 0.02


def test_the_resync_after_an_outage_leaves_what_was_sent_since_in_flight():
    sender = _sender()
    _send(sender, 1, now=0.0)
    sender.on_ack(2, 0, 0.01)
    _send(sender, 2, now=1.0)  # seqs 2, 3 go into the cut
    sender.reset_timers(6.0)  # the peer is heard again
    _send(sender, 1, now=6.001)  # seq 4, sent on the healed link before its first ACK
    sender.on_ack(2, 0, 6.005)  # the first ACK after the outage: nothing new
    assert sender.requeue_unacked(6.005) == 2
    assert _drain(sender, 6.006) == [b'd2', b'd3']
    sender.on_ack(5, 0, 6.012)  # 4 was never sent twice; the copies' ACK is a round trip
    assert sender.retransmitted == 2 and sender.spurious == 0
    assert sender.rtt_sample == pytest.approx(0.006)


def test_delivery_rate_is_bytes_acknowledged_over_the_interval():
    sender = _sender(window=1000)
    for i in range(5):  # one datagram (2 bytes + 28 of IP/UDP) every 10 ms
        _send(sender, 1, now=i * 0.01)
    sender.on_ack(6, 0, 0.05)
    for i in range(5, 10):
        _send(sender, 1, now=i * 0.01)
    sender.on_ack(11, 0, 0.1)
    # d6..d10 (4 x 30 + 31 wire bytes) delivered between the ACK at 50 ms and the one at 100.
    assert sender.rate_sample == pytest.approx(151 / 0.05)


def test_what_leaves_while_the_link_has_too_little_to_send_is_app_limited_until_delivered():
    # BBR's app-limited samples: a delivery-rate sample over a stretch where the link ran
    # out of data measures the sender's pace, not the path's (path_rate.py then takes it as
    # a floor, never as an overload).
    sender = _sender(window=1000)
    _send(sender, 1, now=0.0)            # d1: sent with more waiting
    sender.mark_app_limited()            # then nothing left to send, d1 in flight
    sender.mark_app_limited()            # (a second mark keeps the first one's end)
    _send(sender, 1, now=0.01)           # d2 leaves in the bubble
    sender.on_ack(2, 0, 0.02)            # d1 delivered: its own sample is not app-limited
    assert sender.rate_sample is not None and not sender.rate_sample_app_limited
    _send(sender, 1, now=0.03)           # d3: the bubble lasts until past what was in flight
    sender.on_ack(3, 0, 0.04)            # d2 delivered: app-limited, and the bubble ends
    assert sender.rate_sample is not None and sender.rate_sample_app_limited
    _send(sender, 1, now=0.05)           # d4: at the link's pace again
    sender.on_ack(4, 0, 0.06)            # d3 (sent in the bubble)
    assert sender.rate_sample_app_limited
    sender.on_ack(5, 0, 0.07)            # d4
    assert sender.rate_sample is not None and not sender.rate_sample_app_limited


def test_a_lost_last_datagram_is_probed_after_two_round_trips_not_an_rto():
    # RFC 8985's tail loss probe: nothing sent after it, so no ACK can show its loss.
    sender = ArqSender(window=64, rto=RtoEstimator(initial_s=1.0, min_s=0.2),
                       max_ack_delay_s=0.025)
    assert sender.tail_probe_at() == math.inf  # nothing in flight
    _send(sender, 3, now=0.0)
    assert sender.tail_probe_at() == math.inf  # no round trip known yet: the RTO decides
    sender.on_ack(3, 0, 0.01)                   # d1 and d2 after 10 ms; d3 lost
    assert sender.retx == deque()
    at = sender.tail_probe_at()
    assert at == pytest.approx(0.0 + max(2 * sender.rto.srtt, TLP_MIN_S) + 0.025) and at < 0.2
    assert not sender.tail_probe(at - 0.001)
    assert sender.tail_probe(at)
    assert list(sender.retx) == [3] and sender.tail_probes == 1
    assert not sender.tail_probe(at + 1.0)      # one at a time
    f = sender.pop_retransmission(at)
    assert f is not None and f.seq == 3 and f.probe
    assert sender.tail_probe_at() == math.inf   # until an ACK acknowledges something
    sender.on_ack(4, 0, at + 0.01)
    assert not sender.inflight and sender.spurious == 0


def test_a_probe_answered_by_the_original_is_no_sign_of_reordering():
    sender = ArqSender(window=64, rto=RtoEstimator(initial_s=1.0, min_s=0.2),
                       max_ack_delay_s=0.025)
    _send(sender, 2, now=0.0)
    sender.on_ack(2, 0, 0.01)                   # d1; d2 arrived too, its ACK is late
    assert sender.tail_probe(sender.tail_probe_at())
    sender.pop_retransmission(0.05)
    sender.on_ack(3, 0, 0.051)                  # the original's ACK, sooner than any RTT
    assert not sender.inflight
    assert sender.spurious == 0 and sender.reo_wnd == 0.0


def test_requeue_and_abandon():
    sender = _sender()
    _send(sender, 5)
    sender.on_ack(3, 0, 0.1)
    sender.reset_timers(0.15)  # the link came back (the engine resyncs only then)
    assert sender.requeue_unacked(0.2) == 3
    assert sender.inflight_bytes == 30
    dropped = sender.abandon()
    assert len(dropped) == 3 and sender.base == sender.next_seq and not sender.inflight


@settings(max_examples=150)
@given(st.integers(0, 2**32))
def test_sender_and_receiver_agree_under_random_loss(seed):
    rng = random.Random(seed)
    sender = _sender(window=128)
    receiver = ArqReceiver(span=65536, ack_every=4, ack_delay_s=0.01)
    receiver.window.start(1)
    total = 400
    now = 0.0
    delivered = set()
    while (sender.next_seq <= total or sender.inflight) and now < 1000:
        now += 0.01
        sender.check_timeouts(now)
        batch = []
        while (f := sender.pop_retransmission(now)) is not None:
            batch.append(int(f.datagram[1:]))
        while sender.room > 0 and sender.next_seq <= total and len(batch) < 16:
            batch += _send(sender, 1, now)
        for seq in batch:
            if rng.random() < 0.3:
                continue
            if receiver.on_data(seq, now) is Verdict.ACCEPT:
                assert seq not in delivered
                delivered.add(seq)
        if rng.random() < 0.7:
            w = receiver.window
            sender.on_ack(w.cum, w.mask, now)
    assert delivered == set(range(1, total + 1))
    assert not sender.inflight


def test_receiver_schedules_acks():
    receiver = ArqReceiver(span=100, ack_every=2, ack_delay_s=0.01)
    receiver.window.start(1)
    assert receiver.ack_delay(0.0) == 0.0 and not receiver.ack_pending
    receiver.on_data(1, 0.0)
    assert receiver.ack_due == pytest.approx(0.01) and receiver.ack_pending
    receiver.on_data(2, 0.001)
    assert receiver.ack_due == 0.001
    assert receiver.ack_delay(0.004) == pytest.approx(0.003)  # since the latest arrival
    receiver.ack_sent()
    assert receiver.ack_due == math.inf
    assert receiver.on_data(2, 0.5) is Verdict.TOO_OLD
    assert receiver.ack_due == pytest.approx(0.51)
    assert receiver.ack_delay(0.5) == pytest.approx(0.499)  # a duplicate is no arrival


def test_an_arrival_above_a_hole_is_acknowledged_at_once():
    # The sender's RACK calls a hole lost as soon as it hears of a later arrival: say so now.
    receiver = ArqReceiver(span=100, ack_every=32, ack_delay_s=0.05)
    receiver.window.start(1)
    receiver.on_data(1, 0.0)
    assert receiver.ack_due == pytest.approx(0.05)
    receiver.on_data(3, 0.001)  # 2 is missing
    assert receiver.ack_due == 0.001 and receiver.hole_acks == 1
    receiver.ack_sent()
    receiver.on_data(4, 0.002)  # the same hole: nothing new to say
    assert receiver.ack_due == pytest.approx(0.052)
    receiver.ack_sent()
    receiver.on_data(7, 0.003)  # 5 and 6 missing
    assert receiver.ack_due == 0.003 and receiver.hole_acks == 2
    receiver.ack_sent()
    receiver.on_data(2, 0.004)  # a retransmission fills a hole: no hurry
    assert receiver.ack_due == pytest.approx(0.054) and receiver.hole_acks == 2


def test_a_receiver_for_a_counting_sender_waits_until_the_hole_is_three_old():
    receiver = ArqReceiver(span=100, ack_every=32, ack_delay_s=0.05, dupthresh=3)
    receiver.window.start(1)
    receiver.on_data(1, 0.0)
    receiver.on_data(3, 0.001)
    receiver.on_data(4, 0.002)
    assert receiver.ack_due == pytest.approx(0.05)
    receiver.on_data(5, 0.003)  # three later
    assert receiver.ack_due == 0.003 and receiver.hole_acks == 1


@settings(max_examples=200)
@given(st.lists(st.integers(1, 60), max_size=80, unique=True), st.sampled_from([1, 2, 3]))
def test_holes_ripen_exactly_when_the_sender_may_retransmit_them(order, dupthresh):
    # Model: an ACK is due at once iff an arrival raises the highest seq from h to s and some
    # seq below s - d + 1 and above h - d (one not yet d old before) is still missing.
    receiver = ArqReceiver(span=100, ack_every=1000, ack_delay_s=1.0, dupthresh=dupthresh)
    receiver.window.start(1)
    arrived: set[int] = set()
    highest = 0
    for now, seq in enumerate(order):
        receiver.ack_sent()
        receiver.on_data(seq, float(now))
        arrived.add(seq)
        ripe = seq > highest and any(
            m not in arrived for m in range(max(1, highest - dupthresh + 1),
                                            seq - dupthresh + 1))
        highest = max(highest, seq)
        assert (receiver.ack_due == now) is ripe, (order[:now + 1], seq)


def test_liveness_goes_down_after_silence_and_up_at_once():
    live = Liveness(dead_after_s=2.0, keepalive_s=0.5)
    assert live.probe_due(0.0)
    assert live.heard(0.0) and live.connected
    assert not live.probe_due(0.4) and live.probe_due(0.5)
    live.probed(0.5)
    assert not live.update(2.0) and live.update(2.01)
    assert not live.connected
    assert live.probe_due(2.01) and not live.probe_due(0.9)
    assert live.heard(3.0) and live.connected and live.came_up == 2


def test_an_unreachable_peer_is_probed_faster_than_a_quiet_one():
    live = Liveness(dead_after_s=2.0, keepalive_s=0.5, unreachable_probe_s=0.1)
    live.heard(0.0)
    live.probed(0.0)
    assert live.next_event() == pytest.approx(0.5) and not live.probe_due(0.3)
    assert live.update(2.01) and not live.connected
    live.probed(2.01)
    assert not live.probe_due(2.1) and live.probe_due(2.11)
    assert live.next_event() == pytest.approx(2.11)
    live.heard(2.2)
    assert live.probe_period_s == 0.5
