"""Coordination: a recent nearby claim by another robot blocks a drop; precedence is agreed."""

import math

from achord_ncds.deployment_coordination import ClaimKind, Coordinator, DropClaim
import pytest

INTENT, DROPPED = ClaimKind.INTENT, ClaimKind.DROPPED


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def make(robot='spot1'):
    clock = Clock()
    return Coordinator(robot, radius_m=10.0, window_s=30.0, now=clock), clock


def mine(stamp=100.0):
    return DropClaim('spot1', INTENT, 0.0, 0.0, stamp)


def test_nearby_recent_drop_blocks():
    coordinator, _ = make()
    other = DropClaim('spot2', DROPPED, 6.0, 8.0, 90.0)  # exactly 10 m away
    coordinator.observe(other)
    assert coordinator.blocking(mine()) == other


def test_claim_just_outside_the_radius_does_not_block():
    coordinator, _ = make()
    coordinator.observe(DropClaim('spot2', DROPPED, 10.001, 0.0, 99.0))
    assert coordinator.blocking(mine()) is None


def test_old_claim_does_not_block():
    coordinator, clock = make()
    coordinator.observe(DropClaim('spot2', INTENT, 1.0, 0.0, 50.0))
    clock.t = 80.0
    assert coordinator.blocking(mine(80.0)) == DropClaim('spot2', INTENT, 1.0, 0.0, 50.0)
    clock.t = 80.001
    assert coordinator.blocking(mine(80.001)) is None


def test_earlier_intent_wins_and_later_one_loses():
    coordinator, _ = make()
    earlier = DropClaim('spot2', INTENT, 1.0, 0.0, 99.0)
    coordinator.observe(earlier)
    assert coordinator.blocking(mine(100.0)) == earlier
    coordinator2, _ = make()
    coordinator2.observe(DropClaim('spot2', INTENT, 1.0, 0.0, 100.5))
    assert coordinator2.blocking(mine(100.0)) is None


def test_equal_stamps_go_to_the_smaller_robot_id_on_both_sides():
    a, _ = make('spot1')
    b, _ = make('spot2')
    claim_a = DropClaim('spot1', INTENT, 0.0, 0.0, 100.0)
    claim_b = DropClaim('spot2', INTENT, 1.0, 0.0, 100.0)
    a.observe(claim_b)
    b.observe(claim_a)
    assert a.blocking(claim_a) is None
    assert b.blocking(claim_b) == claim_a


def test_own_claims_echoed_back_are_ignored():
    coordinator, _ = make()
    coordinator.observe(DropClaim('spot1', DROPPED, 0.0, 0.0, 99.0))
    assert coordinator.blocking(mine()) is None
    assert coordinator.counters['own_claims_ignored'] == 1


def test_dropped_radios_are_remembered_after_the_intent_is_replaced():
    coordinator, _ = make()
    coordinator.observe(DropClaim('spot2', DROPPED, 50.0, 0.0, 90.0))
    coordinator.observe(DropClaim('spot2', INTENT, 90.0, 0.0, 95.0))
    assert [c.x_m for c in coordinator.dropped] == [50.0]


def test_out_of_order_claims_keep_the_newest_per_robot():
    coordinator, _ = make()
    coordinator.observe(DropClaim('spot2', INTENT, 1.0, 0.0, 99.0))
    coordinator.observe(DropClaim('spot2', INTENT, 500.0, 0.0, 90.0))  # late, older
    assert coordinator.blocking(mine()).x_m == 1.0


@pytest.mark.parametrize('kwargs, message', [
    ({'robot': ''}, 'claim without a robot id'),
    ({'x_m': math.inf}, "claim by 'spot2': x_m = inf"),
    ({'stamp_s': math.nan}, "claim by 'spot2': stamp_s = nan"),
])
def test_malformed_claim_is_refused(kwargs, message):
    values = {'robot': 'spot2', 'kind': INTENT, 'x_m': 0.0, 'y_m': 0.0, 'stamp_s': 1.0,
              **kwargs}
    with pytest.raises(ValueError, match=message):
        DropClaim(**values)
