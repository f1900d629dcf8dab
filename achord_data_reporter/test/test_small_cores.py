"""Sequencing, replay filter, RTT estimator, pacer, drain meter and ACK batching."""

import math

from achord_data_reporter.ack_batcher import AckBatcher
from achord_data_reporter.buffer_metrics import DrainRateMeter, eta_s
from achord_data_reporter.local_replay_filter import LocalReplayFilter
from achord_data_reporter.pacing import LinkPacer
from achord_data_reporter.rtt_estimator import RttEstimator
from achord_data_reporter.sequencing import SequenceCounter
from hypothesis import given, settings, strategies as st
import pytest


def test_sequence_numbers_start_at_one_per_topic_and_resume_after_restore():
    c = SequenceCounter()
    assert [c.take('a'), c.take('a'), c.take('b')] == [1, 2, 1]
    assert SequenceCounter({'a': 3}).take('a') == 3


def test_replay_filter_remembers_the_last_n_identities():
    f = LocalReplayFilter(capacity=2)
    for ident in [(1, 1), (2, 2), (3, 3)]:
        f.remember('t', ident)
    assert not f.seen('t', (1, 1)) and f.seen('t', (3, 3)) and not f.seen('u', (3, 3))
    assert f.identities('t') == [(2, 2), (3, 3)]


def test_rto_follows_measured_rtt_and_stays_clamped():
    est = RttEstimator(initial_rto_s=1.0, min_rto_s=0.05, max_rto_s=5.0)
    assert est.rto_s == 1.0
    for _ in range(50):
        est.sample(0.1)
    assert est.srtt_s == pytest.approx(0.1)
    assert est.rto_s == pytest.approx(0.1, abs=0.01)
    est.sample(100.0)
    assert est.rto_s == 5.0
    est.sample(math.nan)
    assert est.samples == 51


def test_rto_backs_off_on_expiry_once_per_timeout_until_a_sample():
    est = RttEstimator(initial_rto_s=1.0, min_rto_s=1.0, max_rto_s=5.0)
    est.back_off(10.0)
    assert est.rto_s == 2.0
    est.back_off(11.0)  # within one (new) timeout of the last: the same expiry burst
    assert est.rto_s == 2.0
    est.back_off(12.0)
    est.back_off(16.0)
    est.back_off(30.0)
    assert est.rto_s == 5.0
    est.sample(0.1)
    assert est.rto_s == 1.0, 'a measured round trip ends the back-off'


def test_pacer_holds_while_disconnected_and_releases_one_window(clock):
    p = LinkPacer(default_rate_bytes_per_s=1000, window_s=1.0, min_window_bytes=100,
                  now=clock())
    p.report(connected=False, rate_bytes_per_s=1000, queued_bytes=0, now=clock())
    assert not p.may_send(clock())
    p.report(connected=True, rate_bytes_per_s=1000, queued_bytes=0, now=clock())
    sent = 0
    while p.may_send(clock()):
        p.sent(100, clock())
        sent += 100
    assert sent == 1000
    clock.advance(0.5)
    assert p.level(clock()) == pytest.approx(500)
    assert p.may_send(clock())


def test_a_report_of_nothing_queued_does_not_open_a_second_window(clock):
    p = LinkPacer(default_rate_bytes_per_s=1000, window_s=1.0, min_window_bytes=100,
                  now=clock())
    p.sent(1000, clock())
    p.report(connected=True, rate_bytes_per_s=1000, queued_bytes=0, now=clock())
    assert not p.may_send(clock())
    p.report(connected=True, rate_bytes_per_s=1000, queued_bytes=5000, now=clock())
    assert p.level(clock()) == 5000


@settings(max_examples=50, deadline=None, derandomize=True)
@given(rate=st.floats(100, 1e6), size=st.integers(500, 70000), seconds=st.integers(1, 10))
def test_pacer_never_lets_more_than_rate_times_time_plus_one_window(rate, size, seconds):
    now = 0.0
    p = LinkPacer(default_rate_bytes_per_s=rate, window_s=1.0, min_window_bytes=1024, now=now)
    sent = 0
    for step in range(seconds * 10):
        while p.may_send(now):
            p.sent(size, now)
            sent += size
        now += 0.1
        if step % 3 == 0:  # an optimistic transport that always says it holds nothing
            p.report(connected=True, rate_bytes_per_s=rate, queued_bytes=0, now=now)
    assert sent <= rate * now + p.window_bytes + size


def test_drain_rate_is_measured_without_ramp_up_bias_and_eta_is_inf_while_stalled(clock):
    m = DrainRateMeter(window_s=5.0)
    assert eta_s(1000, m.rate(clock())) == math.inf
    early = DrainRateMeter(window_s=5.0)
    early.acked(10, clock())
    early.acked(10, clock() + 0.1)
    assert not early.measured(clock() + 0.1), 'two ACKs 0.1 s apart are not a rate yet'
    for _ in range(20):
        clock.advance(0.1)
        m.acked(1000, clock())
    assert m.rate(clock()) == pytest.approx(10_000, rel=0.01) and m.measured(clock())
    assert eta_s(50_000, m.rate(clock())) == pytest.approx(5.0, rel=0.01)
    clock.advance(6.0)
    assert m.rate(clock()) == 0.0 and eta_s(1, 0.0) == math.inf and eta_s(0, 0.0) == 0.0


def test_acks_are_batched_by_count_or_delay(clock):
    b = AckBatcher(max_delay_s=0.05, every=3)
    b.received('s', clock(), 2)
    assert b.due(clock()) == []
    b.received('s', clock())
    assert b.due(clock()) == ['s']
    b.received('s', clock())
    clock.advance(0.049)
    assert b.due(clock()) == []
    clock.advance(0.002)
    assert b.due(clock()) == ['s'] and b.pending() == 0


def test_missing_transport_names_what_a_sender_or_any_reporter_lacks():
    from achord_data_reporter.transport_match import missing_transport
    none = {'achord/outbox': 0, 'achord/ack_in': 0, 'achord/inbox': 0, 'achord/ack_out': 0}
    assert missing_transport(none, sending=False) == list(none)
    acks_lost = dict(none, **{'achord/outbox': 1, 'achord/inbox': 1, 'achord/ack_out': 1})
    assert missing_transport(acks_lost, sending=True) == ['achord/ack_in']
    assert missing_transport(acks_lost, sending=False) == []
    assert missing_transport({k: 1 for k in none}, sending=True) == []
