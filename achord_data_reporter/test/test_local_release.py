"""Local delivery paced by the subscribers' acknowledgements, and the republishers' QoS."""

from achord_common.data_classes import (DataClass, History, qos_spec,
                                        republisher_spec)
from achord_data_reporter.local_release import LocalRelease
from achord_data_reporter.records import Delivery
import pytest


def _d(seq, topic='map'):
    return Delivery('spot1', topic, 'std_msgs/msg/String', 1, seq, b'x', 7)


def test_at_most_the_bound_is_out_unacknowledged_and_acks_release_the_rest():
    release = LocalRelease(3)
    published, acked = [], {'map': False}
    for seq in range(1, 11):
        release.add('map', _d(seq))
    publish = lambda key, d: published.append(d.seq) or True  # noqa: E731
    # What is published is done (its pending row goes); the rest waits for the acks.
    assert [d.seq for d in release.pump(publish, lambda key: acked[key])] == [1, 2, 3]
    assert published == [1, 2, 3] and release.waiting == 7 and release.unacked == 3
    # Not acknowledged yet: nothing more goes out, however many ticks pass.
    for _ in range(5):
        assert release.pump(publish, lambda key: acked[key]) == []
    assert published == [1, 2, 3]
    acked['map'] = True
    confirmed = release.pump(publish, lambda key: acked[key])
    assert [d.seq for d in confirmed] == [4, 5, 6]
    assert published == [1, 2, 3, 4, 5, 6]
    while len(release):
        confirmed += release.pump(publish, lambda key: True)
    assert [d.seq for d in confirmed] == list(range(4, 11))
    assert published == list(range(1, 11))


def test_republishers_are_paced_separately():
    release = LocalRelease(2)
    for seq in range(1, 5):
        release.add('slow', _d(seq, 'slow'))
        release.add('fast', _d(seq, 'fast'))
    out = []
    for _ in range(3):
        release.pump(lambda key, d: out.append((key, d.seq)) or True,
                     lambda key: key == 'fast')
    assert [s for k, s in out if k == 'fast'] == [1, 2, 3, 4]
    assert [s for k, s in out if k == 'slow'] == [1, 2]


def test_a_republisher_with_a_shorter_history_gets_a_smaller_window():
    release = LocalRelease(1000)
    for seq in range(1, 11):
        release.add('map', _d(seq))
        release.add('log', _d(seq, 'log'))
    release.set_window('map', 4)  # its topic keeps only 4 samples (an explicit qos.depth)
    release.set_window('log', 5000)  # never more than republish_depth
    out = []
    release.pump(lambda key, d: out.append(key) or True, lambda key: False)
    assert out.count('map') == 4 and out.count('log') == 10


def test_an_undeliverable_delivery_is_confirmed_not_retried():
    release = LocalRelease(2)
    release.add('bad', _d(1))
    assert [d.seq for d in release.pump(lambda key, d: False, lambda key: False)] == [1]
    assert len(release) == 0


def test_bound_must_be_positive():
    with pytest.raises(ValueError):
        LocalRelease(0)


def test_republishers_have_a_bounded_history_of_at_least_the_bound():
    mc = republisher_spec(DataClass.MISSION_CRITICAL, None, 100)
    assert mc.history is History.KEEP_LAST and mc.depth == 100
    assert mc.durability == qos_spec(DataClass.MISSION_CRITICAL).durability
    assert republisher_spec(DataClass.KEY, {'depth': 10}, 100).depth == 100
    assert republisher_spec(DataClass.KEY, {'depth': 500}, 100).depth == 500
    # An explicit keep_all is the deployment's choice.
    assert republisher_spec(DataClass.MISSION_CRITICAL, {'history': 'keep_all'},
                            100).history is History.KEEP_ALL
