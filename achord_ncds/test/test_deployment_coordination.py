"""Coordination: teammates' intents count from local receipt; conflicts go by robot id."""

import math

from achord_ncds.coverage import Coverage
from achord_ncds.deployment_coordination import (ClaimKind, Coordinator, DropClaim, TeamIntent,
                                                 TeamRadio)
import pytest

R = 28.98  # default strong radius; half overlap at ~23.4 m


class Clock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


def make(robot='spot1', t=100.0):
    clock = Clock(t)
    return Coordinator(robot, coverage=Coverage(R, 0.5), window_s=30.0, now=clock), clock


def mine(robot='spot1', x=0.0, t=100.0):
    return DropClaim(robot, ClaimKind.INTENT, x, 0.0, t)


def test_intent_counts_for_the_window_from_local_receipt_not_from_any_stamp():
    coordinator, clock = make(t=5000.0)
    coordinator.update([TeamIntent('spot2', 1.0, 0.0)], [])
    clock.t = 5030.0
    assert coordinator.covering(0.0, 0.0) is not None
    # Re-delivered unchanged (a later delta): the window does not restart.
    coordinator.update([TeamIntent('spot2', 1.0, 0.0)], [])
    clock.t = 5030.001
    assert coordinator.covering(0.0, 0.0) is None
    # The teammate moved its intent: a new intent, a new window.
    coordinator.update([TeamIntent('spot2', 2.0, 0.0)], [])
    assert coordinator.covering(0.0, 0.0) is not None
    assert coordinator.counters['intents_seen'] == 2


def test_intents_seen_counts_each_new_or_moved_intent_once_however_often_it_is_delivered():
    coordinator, _ = make()
    first, second = (TeamIntent('spot2', 1.0, 0.0, 'spot2/intent'),
                     TeamIntent('spot2', 80.0, 0.0, 'spot2/intent_b'))
    for _ in range(3):
        coordinator.update([first, second], [])
    assert coordinator.counters['intents_seen'] == 2
    # Two intent nodes with one label are two intents: neither hides the other.
    assert coordinator.covering(0.0, 0.0) is not None
    assert coordinator.covering(80.0, 0.0) is not None
    coordinator.update([second], [])
    assert coordinator.covering(0.0, 0.0) is None
    assert coordinator.counters['intents_gone'] == 1


def test_an_intent_without_a_robot_id_is_counted_once_and_ignored():
    coordinator, _ = make()
    for _ in range(3):
        coordinator.update([TeamIntent('', 1.0, 0.0, 'x/intent')], [])
    assert coordinator.covering(0.0, 0.0) is None
    assert coordinator.counters['intents_unlabelled'] == 1
    assert coordinator.counters['intents_seen'] == 0


def test_this_robots_clock_going_back_does_not_stretch_a_window():
    coordinator, clock = make(t=5000.0)
    coordinator.update([TeamIntent('spot2', 1.0, 0.0)], [])
    clock.t = 10.0  # stepped back 4990 s (NTP step, sim time reset)
    assert coordinator.covering(0.0, 0.0) is not None
    clock.t = 40.0
    assert coordinator.covering(0.0, 0.0) is not None
    clock.t = 40.001  # at most one window from when the jump was noticed, not 4990 s more
    assert coordinator.covering(0.0, 0.0) is None
    assert coordinator.counters['intent_windows_restarted'] == 1


def test_tombstoned_intent_stops_counting_at_once():
    coordinator, _ = make()
    coordinator.update([TeamIntent('spot2', 1.0, 0.0)], [])
    coordinator.update([], [])
    assert coordinator.covering(0.0, 0.0) is None
    assert coordinator.counters['intents_gone'] == 1


def test_radios_never_expire_and_block_by_overlap_only():
    coordinator, clock = make()
    coordinator.update([], [TeamRadio('spot2/radio0', 'spot2', 50.0, 0.0)])
    clock.t += 1e6
    assert coordinator.covering(50.0 + 23.4, 0.0) is not None
    assert coordinator.covering(50.0 + 23.5, 0.0) is None


def test_conflict_goes_to_the_smaller_robot_id_on_both_sides():
    a, _ = make('spot1', t=100.0)
    b, _ = make('spot2', t=1100.0)  # clocks 1000 s apart: nothing compares them
    a.update([TeamIntent('spot2', 5.0, 0.0)], [])
    b.update([TeamIntent('spot1', 0.0, 0.0)], [])
    assert a.conflict(mine('spot1', 0.0, 100.0)) is None
    assert b.conflict(mine('spot2', 5.0, 1100.0)).owner == 'spot1'


def test_teammate_radio_always_conflicts_and_far_intents_never_do():
    coordinator, _ = make('spot1')
    coordinator.update([TeamIntent('spot0', 40.0, 0.0)], [])
    assert coordinator.conflict(mine()) is None  # smaller id, but no overlap
    coordinator.update([], [TeamRadio('spot9/radio1', 'spot9', 3.0, 0.0)])
    assert coordinator.conflict(mine()).owner == 'spot9'


def test_own_records_are_ignored():
    coordinator, _ = make()
    coordinator.update([TeamIntent('spot1', 0.0, 0.0)],
                       [TeamRadio('spot1/radio0', 'spot1', 0.0, 0.0)])
    assert coordinator.covering(0.0, 0.0) is None
    assert coordinator.counters['own_records_ignored'] == 2


@pytest.mark.parametrize('kwargs, message', [
    ({'robot': ''}, 'claim without a robot id'),
    ({'x_m': math.inf}, "claim by 'spot2': x_m = inf"),
    ({'stamp_s': math.nan}, "claim by 'spot2': stamp_s = nan"),
])
def test_malformed_claim_is_refused(kwargs, message):
    values = {'robot': 'spot2', 'kind': ClaimKind.INTENT, 'x_m': 0.0, 'y_m': 0.0,
              'stamp_s': 1.0, **kwargs}
    with pytest.raises(ValueError, match=message):
        DropClaim(**values)
