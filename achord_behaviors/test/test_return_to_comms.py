"""The return-to-comms state machine: every transition, the hysteresis edges, the escalation."""

from achord_behaviors.checkpoints import TargetMode
from achord_behaviors.return_to_comms import (BehaviorState, Reason, ReturnToComms,
                                              ReturnToCommsConfig, select_backlog)
from behaviors_testing import Clock, corridor, CP, frontier
import pytest

EXPLORING, RETURNING, WAITING = (BehaviorState.EXPLORING, BehaviorState.RETURNING,
                                 BehaviorState.WAITING)
UPPER, LOWER = 300_000, 200_000
ROBOT = (140.0, 0.0)          # at the end of the corridor: far (120) is 20 m of travel away
AT_FAR, AT_MID, AT_NEAR, AT_BASE = (120.5, 0.5), (80.0, 1.0), (30.0, 0.0), (0.0, 0.0)


def make(irm=None, pose=ROBOT, **config):
    clock = Clock()
    irm = irm if irm is not None else corridor(clock)
    machine = ReturnToComms(ReturnToCommsConfig(**config), now=clock, irm=irm)
    if pose is not None:
        machine.observe_pose(pose)
    return machine, clock, irm


def waiting_at_far(**config):
    machine, clock, irm = make(**config)
    machine.observe_backlog(UPPER)
    assert machine.observe_pose(AT_FAR).state is WAITING
    return machine, clock, irm


def test_defaults_are_the_design_constants():
    config = ReturnToCommsConfig()
    assert (config.upper_bytes, config.lower_bytes, config.timeout_s, config.strong_snr_db,
            config.arrival_radius_m) == (300_000, 200_000, 60.0, 20.0, 2.0)
    assert config.target_mode is TargetMode.CHECKPOINT


def test_starts_exploring_with_no_target():
    machine, _, _ = make()
    assert machine.state is EXPLORING and machine.target is None
    assert machine.seconds_without_progress() == 0.0 and machine.episode == 0
    assert machine.reason is None


def test_backlog_just_below_upper_keeps_exploring():
    machine, _, _ = make()
    assert machine.observe_backlog(UPPER - 1) is None
    assert machine.state is EXPLORING


def test_backlog_exactly_at_upper_starts_return_to_nearest_strong_checkpoint():
    machine, clock, _ = make()
    change = machine.observe_backlog(UPPER)
    assert change is not None
    assert (change.previous, change.state, change.reason) == (EXPLORING, RETURNING,
                                                              Reason.BACKLOG_HIGH)
    # weak (125) is nearer the robot but not strong: the nearest strong one is far (120).
    assert change.target.id == 'far' and machine.target.id == 'far'
    assert change.target.distance_m == 20.0
    assert (change.stamp_s, change.backlog_bytes) == (clock.t, UPPER)
    assert machine.counters['returns'] == 1 and machine.episode == 1


def test_return_without_strong_checkpoints_heads_for_base():
    irm = corridor()
    for name in ('near', 'mid', 'far'):
        irm.remove_node(name)
    machine, _, _ = make(irm)
    assert machine.observe_backlog(UPPER).target.id == 'base'


def test_return_before_any_pose_heads_for_base_then_the_first_pose_finds_the_checkpoint():
    machine, _, _ = make(pose=None)
    assert machine.observe_backlog(UPPER).target.id == 'base'
    assert machine.counters['resolved_without_pose'] == 1
    change = machine.observe_pose(ROBOT)
    assert (change.state, change.reason, change.target.id) == (RETURNING,
                                                               Reason.CLOSER_CHECKPOINT, 'far')


def test_backlog_exactly_at_lower_keeps_returning():
    machine, _, _ = make()
    machine.observe_backlog(UPPER)
    assert machine.observe_backlog(LOWER) is None
    assert machine.state is RETURNING


def test_backlog_just_below_lower_resumes_before_arrival():
    machine, _, _ = make()
    machine.observe_backlog(UPPER)
    change = machine.observe_backlog(LOWER - 1)
    assert (change.previous, change.state, change.reason, change.target) == (
        RETURNING, EXPLORING, Reason.BACKLOG_LOW, None)
    assert machine.state is EXPLORING and machine.target is None
    assert machine.counters['resumes'] == 1 and machine.counters['arrivals'] == 0


def test_backlog_inside_band_changes_nothing_in_either_state():
    machine, _, _ = make()
    for backlog in (LOWER, 250_000, UPPER - 1, LOWER):
        assert machine.observe_backlog(backlog) is None
    assert machine.state is EXPLORING
    machine.observe_backlog(UPPER)
    for backlog in (UPPER - 1, 250_000, LOWER, UPPER + 10_000):
        assert machine.observe_backlog(backlog) is None
    assert machine.state is RETURNING


def test_arrival_within_the_radius_starts_waiting_at_the_same_target():
    machine, _, _ = make()
    machine.observe_backlog(UPPER)
    assert machine.observe_pose((122.01, 0.0)) is None  # 2.01 m away: not yet
    change = machine.observe_pose((122.0, 0.0))         # exactly 2 m: arrived
    assert (change.previous, change.state, change.reason, change.target.id) == (
        RETURNING, WAITING, Reason.ARRIVED, 'far')
    assert machine.counters['arrivals'] == 1


def test_arrival_radius_comes_from_the_config():
    machine, _, _ = make(arrival_radius_m=0.1)
    machine.observe_backlog(UPPER)
    assert machine.observe_pose(AT_FAR) is None
    assert machine.observe_pose((120.0, 0.05)).state is WAITING


def test_already_at_the_target_arrives_on_the_next_tick():
    machine, _, _ = make(pose=AT_FAR)
    assert machine.observe_backlog(UPPER).state is RETURNING
    assert machine.tick().state is WAITING


def test_pose_while_exploring_or_waiting_changes_nothing():
    machine, _, _ = make()
    assert machine.observe_pose(AT_FAR) is None and machine.state is EXPLORING
    machine, _, _ = waiting_at_far()
    assert machine.observe_pose(ROBOT) is None and machine.state is WAITING


def test_backlog_below_lower_while_waiting_resumes_exploring():
    machine, _, _ = waiting_at_far()
    change = machine.observe_backlog(LOWER - 1)
    assert (change.previous, change.state) == (WAITING, EXPLORING)


def test_no_progress_timeout_fires_exactly_at_60_s_of_waiting_not_before():
    machine, clock, _ = waiting_at_far()
    start = clock.t
    clock.t = start + 59.999
    assert machine.observe_backlog(UPPER) is None
    assert machine.tick() is None
    assert machine.seconds_without_progress() == pytest.approx(59.999)
    clock.t = start + 60.0
    change = machine.tick()
    assert change is not None
    assert (change.previous, change.state, change.reason) == (WAITING, RETURNING,
                                                              Reason.NO_PROGRESS)
    # The nearest strong checkpoint closer to base than far (120 m) is mid (80 m), not near.
    assert change.target.id == 'mid'
    assert machine.counters['timeouts'] == 1


def test_time_returning_does_not_count_towards_the_escalation():
    machine, clock, _ = make()
    machine.observe_backlog(UPPER)
    clock.t += 500.0
    assert machine.tick() is None and machine.observe_backlog(UPPER + 1) is None
    assert machine.state is RETURNING and machine.seconds_without_progress() == 0.0
    machine.observe_pose(AT_FAR)
    start = clock.t
    clock.t = start + 59.0
    assert machine.tick() is None
    clock.t = start + 60.0
    assert machine.tick().reason is Reason.NO_PROGRESS


def test_timeout_also_fires_on_a_backlog_sample():
    machine, clock, _ = waiting_at_far()
    clock.t += 60.0
    change = machine.observe_backlog(UPPER + 1)
    assert change.reason is Reason.NO_PROGRESS and change.state is RETURNING


def test_decrease_while_waiting_restarts_the_timer():
    machine, clock, _ = waiting_at_far()
    start = clock.t
    clock.t = start + 50.0
    assert machine.observe_backlog(UPPER - 1) is None
    clock.t = start + 109.999
    assert machine.tick() is None
    clock.t = start + 110.0
    assert machine.tick().reason is Reason.NO_PROGRESS


def test_backlog_rising_then_falling_to_old_level_is_not_progress():
    machine, clock, _ = waiting_at_far()
    start = clock.t
    clock.t = start + 20.0
    machine.observe_backlog(UPPER + 50_000)
    clock.t = start + 40.0
    machine.observe_backlog(UPPER)  # back down, but not below the lowest seen
    clock.t = start + 60.0
    assert machine.tick().reason is Reason.NO_PROGRESS


def test_the_lowest_level_is_the_backlog_on_arrival():
    machine, clock, _ = make()
    machine.observe_backlog(UPPER + 100_000)
    machine.observe_backlog(UPPER)  # a decrease on the way does not count ...
    machine.observe_pose(AT_FAR)
    clock.t += 30.0
    machine.observe_backlog(UPPER - 1)  # ... one below the level on arrival does
    clock.t += 59.0
    assert machine.tick() is None


def test_repeated_timeouts_walk_checkpoint_by_checkpoint_to_the_base():
    machine, clock, _ = waiting_at_far()
    targets = []
    for place in (AT_MID, AT_NEAR, AT_BASE):
        clock.t += 60.0
        change = machine.tick()
        targets.append(change.target.id)
        clock.t += 25.0  # driving there: not counted
        assert machine.tick() is None
        assert machine.observe_pose(place).state is WAITING
    assert targets == ['mid', 'near', 'base']
    assert machine.counters['arrivals'] == 4 and machine.episode == 1


def test_timeout_at_base_keeps_waiting_and_is_counted_once_per_period():
    irm = corridor()
    for name in ('near', 'mid', 'far'):
        irm.remove_node(name)
    machine, clock, _ = make(irm, pose=AT_BASE)
    machine.observe_backlog(UPPER)
    machine.tick()
    assert machine.state is WAITING and machine.target.id == 'base'
    clock.t += 60.0
    assert machine.tick() is None
    assert machine.state is WAITING and machine.target.id == 'base'
    assert machine.tick() is None
    assert machine.counters['timeouts_at_base'] == 1
    clock.t += 60.0
    assert machine.tick() is None
    assert machine.counters['timeouts_at_base'] == 2


def test_resuming_exploration_clears_the_timer():
    machine, clock, _ = waiting_at_far()
    machine.observe_backlog(0)
    clock.t += 1000.0
    assert machine.tick() is None
    assert machine.seconds_without_progress() == 0.0


def test_second_return_starts_again_from_the_nearest_checkpoint():
    machine, clock, _ = waiting_at_far()
    clock.t += 60.0
    assert machine.tick().target.id == 'mid'
    machine.observe_backlog(0)
    machine.observe_pose(ROBOT)
    change = machine.observe_backlog(UPPER)
    assert change.target.id == 'far' and machine.episode == 2


def test_new_checkpoints_in_the_irm_are_used_by_the_next_return():
    machine, _, irm = make()
    irm.upsert_node('new', CP, (139.0, 0.0, 0.0), snr_db=40.0)
    irm.upsert_edge('new', 'bc/end')
    assert machine.irm_changed() is None  # exploring: nothing to re-check
    assert machine.observe_backlog(UPPER).target.id == 'new'


def test_clearly_closer_checkpoint_while_returning_replaces_the_target():
    machine, _, irm = make()
    machine.observe_backlog(UPPER)  # far, 20 m
    irm.upsert_node('new', CP, (138.0, 0.0, 0.0), snr_db=40.0)
    irm.upsert_edge('new', 'bc/end')
    change = machine.irm_changed()
    assert (change.state, change.reason, change.target.id) == (RETURNING,
                                                               Reason.CLOSER_CHECKPOINT, 'new')
    assert machine.counters['closer_checkpoints'] == 1


def test_slightly_closer_checkpoint_while_returning_keeps_the_target():
    machine, _, irm = make()
    machine.observe_backlog(UPPER)  # far: 20 m straight line
    irm.upsert_node('new', CP, (125.5, 0.0, 0.0), snr_db=40.0)  # 15.5 m + 5 m margin > 20 m
    irm.upsert_edge('new', 'weak')
    assert machine.irm_changed() is None and machine.target.id == 'far'


def test_escalated_target_is_not_swapped_for_a_nearer_checkpoint():
    machine, clock, irm = waiting_at_far()
    clock.t += 60.0
    machine.tick()  # -> mid
    irm.upsert_node('new', CP, (119.0, 0.0, 0.0), snr_db=40.0)
    irm.upsert_edge('new', 'far')
    assert machine.irm_changed() is None and machine.target.id == 'mid'


def test_target_gone_while_returning_asks_again():
    machine, _, irm = make()
    machine.observe_backlog(UPPER)
    irm.upsert_node('far', CP, (120.0, 0.0, 0.0), snr_db=4.0)  # re-measured: weak now
    change = machine.irm_changed()
    assert (change.reason, change.target.id) == (Reason.TARGET_GONE, 'mid')
    assert machine.counters['targets_gone'] == 1


def test_escalated_target_gone_goes_one_step_closer_to_base_from_the_failed_checkpoint():
    machine, clock, irm = waiting_at_far()
    clock.t += 60.0
    machine.tick()  # -> mid
    irm.upsert_node('mid', CP, (80.0, 0.0, 0.0), snr_db=3.0)  # no longer strong
    assert machine.irm_changed().target.id == 'near'


def test_target_gone_while_waiting_keeps_waiting():
    machine, _, irm = waiting_at_far()
    irm.remove_node('far')
    assert machine.irm_changed() is None and machine.state is WAITING


def frontier_corridor():
    irm = corridor()
    frontier(irm, 'frontier/121_5', (121.0, 5.0, 0.0), attach='far')
    frontier(irm, 'frontier/81_5', (81.0, 5.0, 0.0), attach='mid')
    return irm


def test_frontier_next_to_checkpoint_returns_to_the_frontier_and_waits_there():
    machine, clock, irm = make(frontier_corridor(),
                               target_mode=TargetMode.FRONTIER_NEXT_TO_CHECKPOINT,
                               frontier_radius_m=8.0)
    change = machine.observe_backlog(UPPER)
    assert (change.target.id, change.target.checkpoint_id) == ('frontier/121_5', 'far')
    assert machine.observe_pose(AT_FAR) is None  # at the checkpoint is not at the target
    assert machine.observe_pose((121.0, 4.0)).state is WAITING
    # Arriving there may tombstone the frontier: the robot keeps waiting.
    irm.remove_node('frontier/121_5')
    assert machine.irm_changed() is None
    clock.t += 60.0
    # The escalation is from the checkpoint the frontier stood for, to a frontier next to mid.
    change = machine.tick()
    assert (change.target.id, change.target.checkpoint_id) == ('frontier/81_5', 'mid')


def test_frontier_target_gone_while_returning_falls_back_to_its_checkpoint():
    machine, _, irm = make(frontier_corridor(),
                           target_mode=TargetMode.FRONTIER_NEXT_TO_CHECKPOINT)
    machine.observe_backlog(UPPER)
    irm.remove_node('frontier/121_5')
    change = machine.irm_changed()
    assert (change.reason, change.target.id, change.target.frontier) == (
        Reason.TARGET_GONE, 'far', False)


def test_clock_going_backwards_restarts_the_timer_and_is_counted():
    machine, clock, _ = waiting_at_far()
    clock.t -= 500.0
    assert machine.tick() is None
    assert machine.counters['clock_jumps'] == 1
    clock.t += 59.0
    assert machine.tick() is None
    clock.t += 1.0
    assert machine.tick().reason is Reason.NO_PROGRESS


def test_backlog_destinations_filter_sums_only_those_queues():
    entries = [('base', 250_000), ('spot2', 400_000), ('base', 60_000)]
    assert select_backlog(entries, 710_000, ()) == 710_000
    assert select_backlog(entries, 710_000, {'base'}) == 310_000
    assert select_backlog(entries, 710_000, {'spot3'}) == 0
    # Fed to the machine, only the base's queues start a return.
    machine, _, _ = make()
    assert machine.observe_backlog(select_backlog(entries[1:], 460_000, {'base'})) is None
    assert machine.observe_backlog(select_backlog(entries, 710_000, {'base'})) is not None


@pytest.mark.parametrize('bad', [-1, 1.5, True, None])
def test_bad_backlog_sample_is_rejected(bad):
    machine, _, _ = make()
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
    ({'arrival_radius_m': -1.0}, 'arrival_radius_m = -1.0, expected a finite distance'),
    ({'base_position': (1.0,)}, 'base_position has 1 coordinates'),
])
def test_bad_config_is_rejected_with_a_message_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as raised:
        ReturnToCommsConfig(**kwargs)
    assert message in str(raised.value)


def test_config_is_frozen():
    config = ReturnToCommsConfig()
    with pytest.raises(AttributeError):
        config.upper_bytes = 1  # type: ignore[misc]
