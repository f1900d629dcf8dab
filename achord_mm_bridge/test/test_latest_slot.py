"""Latest value wins: one slot per key, newer replaces unsent, nothing past its lifespan."""

import random

from achord_mm_bridge.freshness import FreshnessFilter
from achord_mm_bridge.latest_slot import LatestSlots, Put, Sample
import pytest


def _sample(number: int, *, topic: str = 'pose', source: str = 'spot1', epoch: int = 1,
            taken_at: float = 0.0, lifespan_s: float = 0.5) -> Sample:
    return Sample(source=source, destination='base', topic=topic, source_epoch=epoch,
                  number=number, data=bytes([number % 256]), taken_at=taken_at,
                  lifespan_s=lifespan_s)


def test_a_newer_sample_replaces_the_unsent_one_and_an_older_one_is_dropped():
    slots = LatestSlots()
    assert slots.put(_sample(1)) is Put.STORED
    assert slots.put(_sample(2)) is Put.SUPERSEDED
    assert slots.put(_sample(1)) is Put.STALE
    assert len(slots) == 1
    assert slots.pop(('spot1', 'base', 'pose')).number == 2
    assert not slots


def test_each_source_and_topic_has_its_own_slot():
    slots = LatestSlots()
    slots.put(_sample(5, topic='pose'))
    slots.put(_sample(1, topic='status'))
    slots.put(_sample(1, source='spot2'))
    assert len(slots) == 3


def test_a_restarted_source_is_newer_whatever_its_number():
    slots = LatestSlots()
    slots.put(_sample(900, epoch=1))
    assert slots.put(_sample(1, epoch=2)) is Put.SUPERSEDED


def test_a_sample_past_its_lifespan_is_never_handed_out():
    slots = LatestSlots()
    slots.put(_sample(1, taken_at=0.0, lifespan_s=0.5))
    slots.put(_sample(1, topic='status', taken_at=0.3, lifespan_s=0.5))
    assert slots.next_expiry() == 0.5
    assert slots.expire(0.5) == 0  # at exactly its lifespan it is still fresh
    taken, expired = slots.take_all(0.6)
    assert expired == 1 and [s.topic for s in taken] == ['status']


def test_slots_are_bounded():
    slots = LatestSlots(max_slots=2)
    slots.put(_sample(1, topic='a'))
    slots.put(_sample(1, topic='b'))
    assert slots.put(_sample(1, topic='c')) is Put.FULL
    assert slots.put(_sample(2, topic='a')) is Put.SUPERSEDED  # a known key still updates


def test_freshness_accepts_only_newer_than_everything_before():
    fresh = FreshnessFilter()
    assert fresh.accept('k', (1, 5))
    assert not fresh.accept('k', (1, 5))  # duplicate
    assert not fresh.accept('k', (1, 3))  # late
    assert fresh.accept('k', (1, 6))
    assert fresh.accept('k', (2, 1))  # the source restarted
    assert fresh.accept('other', (1, 1))


def test_freshness_forgets_the_key_heard_from_longest_ago_when_full():
    fresh = FreshnessFilter(max_keys=2)
    fresh.accept('a', (1, 1))
    fresh.accept('b', (1, 1))
    fresh.accept('a', (1, 2))
    fresh.accept('c', (1, 1))
    assert fresh.evicted == 1 and fresh.newest('b') is None and fresh.newest('a') == (1, 2)


@pytest.mark.parametrize('seed', range(20))
def test_through_slots_and_a_reordering_duplicating_path_samples_only_ever_get_newer(seed):
    """
    Slots, then a path that delays, reorders, duplicates and loses, then freshness.

    Per key the accepted numbers strictly increase, none is accepted twice, and the
    sender's counts add up (put = sent + superseded + stale + expired + still waiting).
    """
    print('seed', seed)
    rng = random.Random(seed)
    slots = LatestSlots()
    fresh = FreshnessFilter()
    numbers = {('spot1', 'base', t): 0 for t in ('a', 'b', 'c')}
    counts = {'put': 0, 'sent': 0, 'superseded': 0, 'stale': 0, 'expired': 0}
    in_flight: list[tuple[float, Sample]] = []
    accepted: dict[tuple, list[int]] = {key: [] for key in numbers}
    now = 0.0
    for _ in range(3000):
        now += rng.random() * 0.02
        key = rng.choice(list(numbers))
        if rng.random() < 0.6:
            numbers[key] += 1
            number = numbers[key] if rng.random() < 0.9 else max(1, numbers[key] - 3)
            counts['put'] += 1
            result = slots.put(Sample(source=key[0], destination=key[1], topic=key[2],
                                      source_epoch=1, number=number, data=b'', taken_at=now,
                                      lifespan_s=0.1))
            if result is not Put.STORED:
                counts[result.value] += 1
        counts['expired'] += slots.expire(now)
        if slots and rng.random() < 0.5:
            sample = slots.pop(rng.choice(slots.keys()))
            counts['sent'] += 1
            for _ in range(2 if rng.random() < 0.2 else 1):  # duplicated on the way
                if rng.random() > 0.1:  # lost otherwise
                    in_flight.append((now + rng.random() * 0.1, sample))
        in_flight.sort(key=lambda item: item[0])
        while in_flight and in_flight[0][0] <= now:
            _, sample = in_flight.pop(0)
            if fresh.accept(sample.key, sample.order):
                accepted[sample.key].append(sample.number)
    assert counts['put'] == (counts['sent'] + counts['superseded'] + counts['stale']
                             + counts['expired'] + len(slots))
    for key, got in accepted.items():
        assert got == sorted(set(got)), key
