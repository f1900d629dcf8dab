"""The return-to-comms state machine: every transition, the hysteresis edges, the timeout."""

from achord_behaviors.checkpoints import BASE, Checkpoint
from achord_behaviors.return_to_comms import (BehaviorState, Reason, ReturnToComms,
                                              ReturnToCommsConfig)
import pytest

EXPLORING, RETURNING, WAITING = (BehaviorState.EXPLORING, BehaviorState.RETURNING,
                                 BehaviorState.WAITING)
UPPER, LOWER = 300_000, 200_000

FAR = Checkpoint('far', distance_to_base_m=120.0, snr_db=25.0, distance_to_robot_m=10.0)
MID = Checkpoint('mid', distance_to_base_m=80.0, snr_db=30.0, distance_to_robot_m=50.0)
NEAR = Checkpoint('near', distance_to_base_m=30.0, snr_db=22.0, distance_to_robot_m=100.0)
WEAK = Checkpoint('weak', distance_to_base_m=100.0, snr_db=12.0, distance_to_robot_m=5.0)


class Clock:
    """A settable clock for the machine's `now`."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def make(checkpoints=(FAR, MID, NEAR, WEAK), **config):
    clock = Clock()
    machine = ReturnToComms(ReturnToCommsConfig(**config), now=clock, checkpoints=checkpoints)
    return machine, clock


def test_defaults_are_the_design_constants():
    config = ReturnToCommsConfig()
    assert (config.upper_bytes, config.lower_bytes, config.timeout_s, config.strong_snr_db) \
        == (300_000, 200_000, 60.0, 20.0)


def test_starts_exploring_with_no_target():
    machine, _ = make()
    assert machine.state is EXPLORING and machine.target is None
    assert machine.seconds_without_progress() == 0.0


def test_backlog_just_below_upper_keeps_exploring():
    machine, _ = make()
    assert machine.observe_backlog(UPPER - 1) is None
    assert machine.state is EXPLORING


def test_backlog_exactly_at_upper_starts_return_to_nearest_strong_checkpoint():
    machine, clock = make()
    change = machine.observe_backlog(UPPER)
    assert change is not None
    assert (change.previous, change.state, change.reason) == (EXPLORING, RETURNING,
                                                              Reason.BACKLOG_HIGH)
    # WEAK is nearer the robot but not strong: the nearest strong one is FAR.
    assert change.target == FAR and machine.target == FAR
    assert (change.stamp_s, change.backlog_bytes) == (clock.t, UPPER)
    assert machine.counters['returns'] == 1


def test_return_without_strong_checkpoints_heads_for_base():
    machine, _ = make(checkpoints=(WEAK,))
    assert machine.observe_backlog(UPPER).target == BASE


def test_backlog_exactly_at_lower_keeps_returning():
    machine, _ = make()
    machine.observe_backlog(UPPER)
    assert machine.observe_backlog(LOWER) is None
    assert machine.state is RETURNING


def test_backlog_just_below_lower_resumes_exploring():
    machine, _ = make()
    machine.observe_backlog(UPPER)
    change = machine.observe_backlog(LOWER - 1)
    assert (change.previous, change.state, change.reason, change.target) == (
        RETURNING, EXPLORING, Reason.BACKLOG_LOW, None)
    assert machine.state is EXPLORING and machine.target is None
    assert machine.counters['resumes'] == 1


def test_backlog_inside_band_changes_nothing_in_either_state():
    machine, _ = make()
    for backlog in (LOWER, 250_000, UPPER - 1, LOWER):
        assert machine.observe_backlog(backlog) is None
    assert machine.state is EXPLORING
    machine.observe_backlog(UPPER)
    for backlog in (UPPER - 1, 250_000, LOWER, UPPER + 10_000):
        assert machine.observe_backlog(backlog) is None
    assert machine.state is RETURNING


def test_arrival_while_returning_starts_waiting_at_the_same_checkpoint():
    machine, _ = make()
    machine.observe_backlog(UPPER)
    change = machine.arrived()
    assert (change.previous, change.state, change.reason, change.target) == (
        RETURNING, WAITING, Reason.ARRIVED, FAR)
    assert machine.counters['arrivals'] == 1


@pytest.mark.parametrize('setup', ['exploring', 'waiting'])
def test_arrival_outside_returning_is_ignored_and_counted(setup):
    machine, _ = make()
    if setup == 'waiting':
        machine.observe_backlog(UPPER)
        machine.arrived()
    before = machine.state
    assert machine.arrived() is None
    assert machine.state is before
    assert machine.counters['ignored_arrivals'] == 1


def test_backlog_below_lower_while_waiting_resumes_exploring():
    machine, _ = make()
    machine.observe_backlog(UPPER)
    machine.arrived()
    change = machine.observe_backlog(LOWER - 1)
    assert (change.previous, change.state) == (WAITING, EXPLORING)


def test_no_progress_timeout_fires_exactly_at_60_s_not_before():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    machine.arrived()
    start = clock.t
    clock.t = start + 59.999
    assert machine.observe_backlog(UPPER) is None
    assert machine.tick() is None
    clock.t = start + 60.0
    change = machine.tick()
    assert change is not None
    assert (change.previous, change.state, change.reason) == (WAITING, RETURNING,
                                                              Reason.NO_PROGRESS)
    # One strong checkpoint closer to base than FAR (120 m) is MID (80 m), not NEAR.
    assert change.target == MID
    assert machine.counters['timeouts'] == 1


def test_timeout_also_fires_on_a_backlog_sample():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    clock.t += 60.0
    change = machine.observe_backlog(UPPER + 1)
    assert change.reason is Reason.NO_PROGRESS and change.state is RETURNING


def test_timeout_while_still_returning_picks_a_closer_target():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    clock.t += 60.0
    change = machine.tick()
    assert (change.previous, change.state, change.target) == (RETURNING, RETURNING, MID)


def test_decrease_restarts_the_timer():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    start = clock.t
    clock.t = start + 50.0
    assert machine.observe_backlog(UPPER - 1) is None
    clock.t = start + 109.999
    assert machine.tick() is None
    clock.t = start + 110.0
    assert machine.tick().reason is Reason.NO_PROGRESS


def test_backlog_rising_then_falling_to_old_level_is_not_progress():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    start = clock.t
    clock.t = start + 20.0
    machine.observe_backlog(UPPER + 50_000)
    clock.t = start + 40.0
    machine.observe_backlog(UPPER)  # back down, but not below the lowest seen
    clock.t = start + 60.0
    assert machine.tick().reason is Reason.NO_PROGRESS


def test_seconds_without_progress_counts_from_the_last_decrease():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    clock.t += 12.5
    assert machine.seconds_without_progress() == 12.5


def test_repeated_timeouts_walk_checkpoint_by_checkpoint_to_base():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    targets = []
    for _ in range(3):
        clock.t += 60.0
        targets.append(machine.tick().target)
    assert targets == [MID, NEAR, BASE]


def test_timeout_at_base_keeps_waiting_and_is_counted_once_per_period():
    machine, clock = make(checkpoints=())
    machine.observe_backlog(UPPER)
    machine.arrived()
    clock.t += 60.0
    assert machine.tick() is None
    assert machine.state is WAITING and machine.target == BASE
    assert machine.tick() is None
    assert machine.counters['timeouts_at_base'] == 1
    clock.t += 60.0
    assert machine.tick() is None
    assert machine.counters['timeouts_at_base'] == 2


def test_timer_after_a_timeout_restarts_from_the_current_backlog():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    clock.t += 30.0
    machine.observe_backlog(UPPER + 40_000)
    clock.t += 30.0
    assert machine.tick().target == MID
    # The lowest level is now the latest sample, so a small decrease counts as progress.
    clock.t += 30.0
    machine.observe_backlog(UPPER + 39_999)
    clock.t += 59.0
    assert machine.tick() is None


def test_resuming_exploration_clears_the_timer():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    machine.observe_backlog(0)
    clock.t += 1000.0
    assert machine.tick() is None
    assert machine.seconds_without_progress() == 0.0


def test_second_return_starts_again_from_the_nearest_checkpoint():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    clock.t += 60.0
    machine.tick()
    machine.observe_backlog(0)
    assert machine.observe_backlog(UPPER).target == FAR


def test_checkpoints_can_be_replaced_while_exploring():
    machine, _ = make(checkpoints=())
    machine.set_checkpoints([NEAR])
    assert machine.observe_backlog(UPPER).target == NEAR


def test_clock_going_backwards_restarts_the_timer_and_is_counted():
    machine, clock = make()
    machine.observe_backlog(UPPER)
    clock.t -= 500.0
    assert machine.tick() is None
    assert machine.counters['clock_jumps'] == 1
    clock.t += 59.0
    assert machine.tick() is None
    clock.t += 1.0
    assert machine.tick().reason is Reason.NO_PROGRESS


@pytest.mark.parametrize('bad', [-1, 1.5, True, None])
def test_bad_backlog_sample_is_rejected(bad):
    machine, _ = make()
    with pytest.raises(ValueError, match='backlog_bytes'):
        machine.observe_backlog(bad)
    assert machine.counters['backlog_samples'] == 0


@pytest.mark.parametrize('kwargs, message', [
    ({'lower_bytes': 300_000}, 'lower_bytes = 300000 must be less than upper_bytes = 300000'),
    ({'lower_bytes': 400_000}, 'lower_bytes = 400000 must be less than upper_bytes = 300000'),
    ({'upper_bytes': -5}, 'upper_bytes = -5, expected an integer number of bytes >= 0'),
    ({'lower_bytes': 2.5}, 'lower_bytes = 2.5, expected an integer'),
    ({'timeout_s': 0.0}, 'timeout_s = 0.0, expected a finite time > 0 s'),
    ({'timeout_s': float('inf')}, 'timeout_s = inf'),
    ({'strong_snr_db': float('nan')}, 'strong_snr_db is NaN'),
])
def test_bad_config_is_rejected_with_a_message_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as raised:
        ReturnToCommsConfig(**kwargs)
    assert message in str(raised.value)


def test_config_is_frozen():
    config = ReturnToCommsConfig()
    with pytest.raises(AttributeError):
        config.upper_bytes = 1  # type: ignore[misc]
