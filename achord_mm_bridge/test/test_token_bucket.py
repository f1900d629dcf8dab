"""Token buckets keep exact long-run rates; the scheduler shares a link by allocation."""

from collections import Counter

from achord_mm_bridge.token_bucket import Allocation, LinkScheduler, TokenBucket
import pytest


def test_bucket_refills_at_rate_up_to_burst():
    bucket = TokenBucket(1000.0, 500.0, 0.0)
    assert bucket.can_send(0.0)
    bucket.charge(800)
    assert bucket.tokens == -300
    assert not bucket.can_send(0.2)
    assert bucket.time_until_positive(0.2) == pytest.approx(0.1, abs=1e-6)
    assert bucket.refill(10.0) == 500.0


def test_bucket_rejects_bad_rates():
    with pytest.raises(ValueError, match='rate'):
        TokenBucket(0.0, 1.0, 0.0)


def _run(scheduler, topics, seconds, size=1200, step=0.001):
    sent = Counter()
    now = 0.0
    while now < seconds:
        while True:
            grant = scheduler.grant({t: 10**9 for t in topics}, now)
            if grant is None:
                break
            scheduler.charge(grant, size)
            sent[grant.topic] += size
        now += step
    return sent


def test_saturated_topics_get_their_allocations():
    link = TokenBucket(100000.0, 5000.0, 0.0)
    allocations = {'map': Allocation(50000.0, 3000.0, 1),
                   'artifacts': Allocation(30000.0, 3000.0, 0),
                   'telemetry': Allocation(20000.0, 3000.0, 1)}
    scheduler = LinkScheduler(link, allocations, work_conserving=False)
    sent = _run(scheduler, list(allocations), 60.0)
    for topic, alloc in allocations.items():
        assert sent[topic] / 60.0 == pytest.approx(alloc.rate_bytes_per_s, rel=0.05)


def test_work_conserving_lends_spare_budget_mission_critical_first():
    link = TokenBucket(100000.0, 5000.0, 0.0)
    allocations = {'map': Allocation(20000.0, 3000.0, 1),
                   'artifacts': Allocation(20000.0, 3000.0, 0)}
    lending = LinkScheduler(link, allocations, work_conserving=True)
    sent = _run(lending, list(allocations), 30.0)
    assert sum(sent.values()) / 30.0 == pytest.approx(100000.0, rel=0.05)
    assert sent['map'] / 30.0 == pytest.approx(20000.0, rel=0.05)
    assert sent['artifacts'] / 30.0 == pytest.approx(80000.0, rel=0.05)


def test_idle_topic_allocation_goes_to_others_and_link_is_never_exceeded():
    link = TokenBucket(50000.0, 5000.0, 0.0)
    allocations = {'a': Allocation(25000.0, 3000.0, 1), 'b': Allocation(25000.0, 3000.0, 1)}
    scheduler = LinkScheduler(link, allocations, work_conserving=True)
    sent = _run(scheduler, ['a'], 30.0)
    assert sent['a'] / 30.0 == pytest.approx(50000.0, rel=0.05)


def test_equal_priorities_take_turns():
    link = TokenBucket(1e9, 1e9, 0.0)
    scheduler = LinkScheduler(link, {}, work_conserving=True, quantum_bytes=1000)
    picks = [scheduler.grant({'x': 5000, 'y': 5000}, 0.0).topic for _ in range(6)]
    assert picks.count('x') == picks.count('y') == 3


def test_new_allocations_on_a_running_link_apply_from_then_on():
    link = TokenBucket(100000.0, 5000.0, 0.0)
    scheduler = LinkScheduler(link, {'map': Allocation(60000.0, 3000.0, 1),
                                     'telemetry': Allocation(20000.0, 3000.0, 1)},
                              work_conserving=False)
    scheduler.scale(0.5)  # the path carries half the budget: shares run at half
    sent, now = Counter(), 0.0
    while now < 60.0:
        later = now >= 30.0
        if later and 'artifacts' not in scheduler.allocations:
            scheduler.set_allocations({'map': Allocation(20000.0, 3000.0, 1),
                                       'artifacts': Allocation(60000.0, 3000.0, 0)}, now)
        waiting = {'map': 10**9, 'telemetry': 10**9, **({'artifacts': 10**9} if later else {})}
        while (grant := scheduler.grant(waiting, now)) is not None:
            scheduler.charge(grant, 1200)
            sent[(grant.topic, later)] += 1200
        now += 0.001
    assert sent[('map', False)] / 30 == pytest.approx(30000.0, rel=0.05)
    assert sent[('telemetry', False)] / 30 == pytest.approx(10000.0, rel=0.05)
    assert sent[('map', True)] / 30 == pytest.approx(10000.0, rel=0.05)
    assert sent[('artifacts', True)] / 30 == pytest.approx(30000.0, rel=0.05)
    # telemetry lost its allocation: only the link (100 kB/s) limits it, it takes the rest
    assert sent[('telemetry', True)] / 30 == pytest.approx(60000.0, rel=0.05)
