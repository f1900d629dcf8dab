"""Diagnostics levels: growing counters raise them, quiet clears them; stranded data is ERROR."""

from achord_common.health import (CounterWatch, Level, ProgressWatch, Rule, summary,
                                  worst)
import pytest

RULES = (Rule('drop_bad_tag', Level.ERROR, 'datagrams with a bad tag'),
         Rule('drop_*', Level.WARN))


def test_a_growing_counter_raises_its_level_and_clears_after_the_quiet_period():
    watch = CounterWatch(RULES, quiet_s=10.0)
    assert watch.update({'drop_bad_tag': 0}, 0.0) == []
    problems = watch.update({'drop_bad_tag': 1_280_000}, 1.0)
    assert worst(problems) is Level.ERROR
    assert 'datagrams with a bad tag: +1.28e+06' in problems[0].text
    assert worst(watch.update({'drop_bad_tag': 1_280_000}, 10.9)) is Level.ERROR
    assert watch.update({'drop_bad_tag': 1_280_000}, 11.0) == []  # quiet for 10 s: clear


def test_growth_again_after_quiet_is_a_new_episode():
    watch = CounterWatch(RULES, quiet_s=5.0)
    watch.update({'drop_replayed': 3}, 0.0)
    assert watch.update({'drop_replayed': 3}, 6.0) == []
    problems = watch.update({'drop_replayed': 5}, 7.0)
    assert [p.level for p in problems] == [Level.WARN]
    assert '+2 ' in problems[0].text  # counts this episode, not the total


def test_a_counter_that_keeps_growing_never_clears():
    watch = CounterWatch(RULES, quiet_s=2.0)
    for second in range(20):
        assert worst(watch.update({'drop_unknown_sender': second + 1}, float(second))) \
            is Level.WARN


def test_the_first_matching_rule_decides_and_unmatched_counters_are_ignored():
    watch = CounterWatch(RULES, quiet_s=5.0)
    problems = watch.update({'drop_bad_tag': 1, 'drop_replayed': 1, 'datagrams_sent': 99}, 0.0)
    assert [p.level for p in problems] == [Level.ERROR, Level.WARN]
    assert 'datagrams_sent' not in summary(problems, 'ok')
    assert summary([], 'all good') == 'all good'


def test_a_counter_nonzero_at_start_counts_as_grown():
    """A node that started with lost store rows says so for one quiet period."""
    watch = CounterWatch([Rule('store_lost_rows', Level.ERROR)], quiet_s=5.0)
    assert worst(watch.update({'store_lost_rows': 4}, 0.0)) is Level.ERROR
    assert watch.update({'store_lost_rows': 4}, 5.0) == []


def test_queued_data_without_progress_while_connected_is_stranded():
    watch = ProgressWatch(stranded_after_s=30.0)
    assert watch.update({'base': (157, True, 10)}, 0.0) == []
    assert watch.update({'base': (157, True, 10)}, 30.0) == []
    problems = watch.update({'base': (157, True, 10)}, 30.5)
    assert worst(problems) is Level.ERROR and 'base stranded' in problems[0].text
    assert watch.update({'base': (150, True, 17)}, 31.0) == []  # progress: clear at once


def test_a_cut_link_or_an_empty_queue_is_not_a_stall():
    watch = ProgressWatch(stranded_after_s=5.0)
    for t in range(0, 60, 5):
        assert watch.update({'down': (10, False, 0), 'idle': (0, True, 3)}, float(t)) == []
    watch.update({'down': (10, True, 0)}, 60.0)  # reconnects: the clock starts now
    assert watch.update({'down': (10, True, 0)}, 64.0) == []
    assert worst(watch.update({'down': (10, True, 0)}, 65.5)) is Level.ERROR


@pytest.mark.parametrize('bad', [0.0, -1.0])
def test_periods_must_be_positive(bad):
    with pytest.raises(ValueError, match='must be > 0'):
        CounterWatch(RULES, quiet_s=bad)
    with pytest.raises(ValueError, match='must be > 0'):
        ProgressWatch(stranded_after_s=bad)
