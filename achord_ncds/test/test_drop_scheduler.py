"""The drop scheduler: trigger, site choice and backtracking, coordination, jams, empty."""

import math
import random

from achord_ncds.coverage import Disc
from achord_ncds.deployment_coordination import ClaimKind, DropClaim, TeamIntent, TeamRadio
from achord_ncds.dispenser_protocol import Command, decode_frame, encode, request
from achord_ncds.drop_scheduler import (Announce, BackOff, ClearGoal, DropScheduler,
                                        DropSchedulerConfig, Exhausted, HOLD_LABEL, Phase,
                                        ProposeGoal, SendDrop)
from achord_ncds.drop_site import team_records, TeamRecords, trail_sites
from achord_ncds.simulated_dispenser import SimulatedDispenser
from achord_ncds.slots import DropResult, result_of, SlotUse
from achord_ncds.steady_clock import SteadyClock
from irm_trail import add_trail, irm_of
import pytest

WEAK, STRONG = 15.0, 25.0  # dB, either side of the 23 dB drop threshold
INTENT, DROPPED, WITHDRAWN = ClaimKind.INTENT, ClaimKind.DROPPED, ClaimKind.WITHDRAWN
HALF_OVERLAP_M = 23.42  # equal 28.98 m discs share half their area at this distance


class Clock:
    def __init__(self, t=1000.0):
        self.t = t

    def __call__(self):
        return self.t


def make(robot='spot1', t=1000.0, irm=None, max_step_s=None, **config):
    clock = Clock(t)
    trail = (lambda x, y: ()) if irm is None else (
        lambda x, y: trail_sites(irm, robot, x, y, scheduler_config.backtrack_range_m))
    scheduler_config = DropSchedulerConfig(**{'intent_hold_s': 1.0, **config})
    steady = None if max_step_s is None else SteadyClock(clock, max_step_s=max_step_s)
    return DropScheduler(scheduler_config, robot, now=clock, steady=steady, trail=trail), clock


def team(intents=(), radios=()):
    return TeamRecords(tuple(intents), tuple(radios), ())


def kinds(actions):
    return [a.claim.kind if isinstance(a, Announce) else type(a) for a in actions]


def announced(scheduler, clock, x=50.0):
    actions = scheduler.observe_link(x, 0.0, WEAK)
    assert kinds(actions) == [INTENT, ProposeGoal]
    return actions[0].claim


def dropping(scheduler, clock, x=50.0):
    announced(scheduler, clock, x)
    clock.t += 1.0
    actions = scheduler.tick()
    assert actions == [SendDrop(0, 1)]
    return actions


# ----------------------------------------------------------------- trigger and plain drops
def test_strong_link_does_not_drop():
    scheduler, _ = make()
    assert scheduler.observe_link(50.0, 0.0, STRONG) == []
    assert scheduler.phase is Phase.IDLE and scheduler.goal is None


@pytest.mark.parametrize('snr, drops', [(23.0, False), (22.99, True), (3.0, True),
                                        (2.99, False), (-math.inf, False)])
def test_drops_here_only_below_the_bound_and_at_least_at_the_site_minimum(snr, drops):
    scheduler, _ = make()
    assert bool(scheduler.observe_link(50.0, 0.0, snr)) is drops


def test_weak_link_announces_an_intent_and_holds_where_it_announced():
    scheduler, clock = make()
    claim = announced(scheduler, clock)
    assert claim == DropClaim('spot1', INTENT, 50.0, 0.0, clock.t)
    assert scheduler.phase is Phase.ANNOUNCED
    assert scheduler.goal == ProposeGoal(50.0, 0.0, HOLD_LABEL)


def test_drop_is_sent_exactly_when_the_intent_hold_ends():
    scheduler, clock = make()
    announced(scheduler, clock)
    clock.t += 0.999
    assert scheduler.tick() == []
    clock.t += 0.001
    assert scheduler.tick() == [SendDrop(0, 1)]
    assert scheduler.phase is Phase.DROPPING and scheduler.goal is not None


def test_successful_drop_announces_the_radio_releases_the_hold_and_covers_the_place():
    scheduler, clock = make()
    dropping(scheduler, clock)
    clock.t += 0.5
    actions = scheduler.on_result(0, DropResult.OK)
    assert actions == [Announce(DropClaim('spot1', DROPPED, 50.0, 0.0, clock.t), 0),
                       ClearGoal()]
    assert scheduler.phase is Phase.IDLE and scheduler.goal is None
    assert (50.0, 0.0) in scheduler.radios
    assert scheduler.observe_link(60.0, 0.0, WEAK) == []
    assert scheduler.counters['skipped_own_coverage'] == 1
    assert scheduler.counters['drops'] == 1 and scheduler.slots.remaining == 5
    assert scheduler.counters['backtracks'] == 0


def test_no_drop_where_the_base_covers_half_the_disc():
    scheduler, _ = make()
    assert scheduler.observe_link(HALF_OVERLAP_M - 0.1, 0.0, WEAK) == []
    assert scheduler.counters['skipped_own_coverage'] == 1
    assert scheduler.observe_link(HALF_OVERLAP_M + 0.1, 0.0, WEAK) != []


# ----------------------------------------------------------------- teammates
def test_teammate_radio_overlapping_skips_and_below_the_fraction_does_not():
    scheduler, _ = make()
    scheduler.observe_team(team(radios=[TeamRadio('spot2/radio0', 'spot2', 100.0, 0.0)]))
    assert scheduler.observe_link(100.0 + HALF_OVERLAP_M - 0.1, 0.0, WEAK) == []
    assert scheduler.counters['skipped_for_teammate'] == 1
    assert scheduler.counters['skipped_own_coverage'] == 0
    assert kinds(scheduler.observe_link(100.0 + HALF_OVERLAP_M + 0.1, 0.0, WEAK)) == [
        INTENT, ProposeGoal]


def test_teammate_intent_seen_before_announcing_skips_once_per_episode():
    scheduler, _ = make()
    scheduler.observe_team(team([TeamIntent('spot9', 52.0, 0.0)]))  # a larger id: still skip
    for _ in range(5):
        assert scheduler.observe_link(50.0, 0.0, WEAK) == []
    assert scheduler.counters['skipped_for_teammate'] == 1
    assert scheduler.counters['intents'] == 0
    scheduler.observe_link(50.0, 0.0, STRONG)  # the episode ends
    scheduler.observe_link(50.0, 0.0, WEAK)
    assert scheduler.counters['skipped_for_teammate'] == 2


def test_teammate_intent_expires_by_local_receipt_time():
    scheduler, clock = make(claim_window_s=30.0)
    scheduler.observe_team(team([TeamIntent('spot2', 52.0, 0.0)]))
    clock.t += 30.0
    assert scheduler.observe_link(50.0, 0.0, WEAK) == []
    clock.t += 0.001
    assert kinds(scheduler.observe_link(50.0, 0.0, WEAK)) == [INTENT, ProposeGoal]


def test_tombstoned_teammate_intent_stops_counting():
    scheduler, _ = make()
    scheduler.observe_team(team([TeamIntent('spot2', 52.0, 0.0)]))
    assert scheduler.observe_link(50.0, 0.0, WEAK) == []
    scheduler.observe_team(team())
    assert kinds(scheduler.observe_link(50.0, 0.0, WEAK)) == [INTENT, ProposeGoal]


@pytest.mark.parametrize('first', ['spot1', 'spot2'])
def test_conflicting_intents_smaller_id_keeps_other_withdraws_without_clocks(first):
    """Clocks 1000 s apart, either robot announcing first: the ids decide, never stamps."""
    spot1, clock1 = make('spot1', t=1000.0)
    spot2, clock2 = make('spot2', t=2000.0)
    order = [(spot1, 50.0), (spot2, 53.0)]
    if first == 'spot2':
        order.reverse()
    claims = {}
    for scheduler, x in order:
        claims[scheduler] = scheduler.observe_link(x, 0.0, WEAK)[0].claim
        clock1.t += 0.1
        clock2.t += 0.1
    # Each robot's IRM now relays the other's intent (within the hold).
    keep = spot1.observe_team(team([TeamIntent('spot2', 53.0, 0.0)]))
    give = spot2.observe_team(team([TeamIntent('spot1', 50.0, 0.0)]))
    assert keep == []
    assert kinds(give) == [WITHDRAWN, ClearGoal, BackOff]
    assert give[0].claim.x_m == 53.0 and give[2] == BackOff(Disc(50.0, 0.0, 'spot1'))
    assert spot2.counters['skipped_for_teammate'] == 1 and spot2.goal is None
    clock1.t += 1.0
    clock2.t += 1.0
    # spot1 holds on while spot2's intent is live (spot2 might have dropped unaware) ...
    assert spot1.tick() == [] and spot1.counters['waits_for_teammate'] == 1
    # ... and drops once spot2's WITHDRAWN has tombstoned it.
    spot1.observe_team(team())
    assert spot1.tick() == [SendDrop(0, 1)]
    assert spot2.phase is Phase.BACKOFF


def test_keeper_withdraws_when_the_unaware_teammate_dropped_after_all():
    spot1, clock = make('spot1')
    announced(spot1, clock, 50.0)
    spot1.observe_team(team([TeamIntent('spot2', 53.0, 0.0)]))  # spot2 announced first
    clock.t += 5.0
    assert spot1.tick() == []
    # spot2's hold ended before spot1's intent reached it: its radio arrives instead.
    actions = spot1.observe_team(team(radios=[TeamRadio('spot2/radio0', 'spot2', 53.0, 0.0)]))
    assert kinds(actions) == [WITHDRAWN, ClearGoal, BackOff]
    assert spot1.counters['drops'] == 0


def test_teammate_radio_appearing_during_the_hold_withdraws_even_a_smaller_id():
    scheduler, clock = make('spot1')
    announced(scheduler, clock)
    actions = scheduler.observe_team(team(radios=[TeamRadio('spot7/radio2', 'spot7', 51.0,
                                                            0.0)]))
    assert kinds(actions) == [WITHDRAWN, ClearGoal, BackOff]


def test_teammate_intents_do_not_stop_a_drop_already_sent():
    scheduler, clock = make('spot2')
    dropping(scheduler, clock)
    assert scheduler.observe_team(team([TeamIntent('spot1', 50.0, 0.0)])) == []
    assert scheduler.phase is Phase.DROPPING


# ----------------------------------------------------------------- backtracking
def trail_irm():
    """Return a trail along y = 0 from x = 40 towards the robot at x = 100."""
    irm = irm_of('spot1')
    add_trail(irm, 'spot1', [(40.0, 28.0, 'junction'), (50.0, 27.0), (60.0, 26.0),
                             (70.0, 24.0, 'junction'), (80.0, 22.0), (90.0, 19.0),
                             (95.0, 16.0)])
    return irm


def test_backtrack_chooses_a_junction_within_range_over_a_nearer_breadcrumb():
    scheduler, clock = make(irm=trail_irm(), backtrack_range_m=35.0)
    actions = scheduler.observe_link(100.0, 0.0, WEAK)
    # spot1/bc/3 (x 70, 30 m behind) beats here and the nearer crumbs; bc/0 is out of range.
    assert actions == [ProposeGoal(70.0, 0.0, 'spot1/bc/3')]
    assert scheduler.phase is Phase.BACKTRACKING
    assert scheduler.counters['backtracks_started'] == 1
    # Driving back: not there yet, no intent.
    assert scheduler.observe_pose(75.0, 0.0) == []
    actions = scheduler.observe_pose(71.0, 0.5)
    assert kinds(actions) == [INTENT, ProposeGoal]
    assert (actions[0].claim.x_m, actions[0].claim.y_m) == (71.0, 0.5)
    assert actions[1] == ProposeGoal(71.0, 0.5, HOLD_LABEL)
    clock.t += 1.0
    assert scheduler.tick() == [SendDrop(0, 1)]
    actions = scheduler.on_result(0, DropResult.OK)
    assert kinds(actions) == [DROPPED, ClearGoal]
    assert (actions[0].claim.x_m, actions[0].claim.y_m) == (71.0, 0.5)
    assert scheduler.counters['backtracks'] == 1 and scheduler.counters['drops'] == 1


def test_without_a_junction_the_farthest_site_along_the_trail_wins_and_that_is_here():
    irm = irm_of('spot1')
    add_trail(irm, 'spot1', [(60.0, 26.0), (70.0, 24.0), (80.0, 22.0)])
    scheduler, _ = make(irm=irm)
    assert kinds(scheduler.observe_link(85.0, 0.0, WEAK)) == [INTENT, ProposeGoal]


def test_below_the_comms_floor_the_robot_must_backtrack_to_a_recorded_site():
    scheduler, _ = make(irm=trail_irm(), backtrack_range_m=12.0)
    actions = scheduler.observe_link(100.0, 0.0, -10.0)
    assert actions == [ProposeGoal(95.0, 0.0, 'spot1/bc/6')]  # here has no comms: 5 m back


def test_nothing_qualifies_no_drop_counted_once():
    irm = irm_of('spot1')
    add_trail(irm, 'spot1', [(90.0, 2.0), (95.0, math.nan)])
    scheduler, _ = make(irm=irm)
    for _ in range(3):
        assert scheduler.observe_link(100.0, 0.0, -5.0) == []
    assert scheduler.counters['no_drop_site'] == 1
    assert scheduler.phase is Phase.IDLE and scheduler.goal is None


def test_backtrack_timeout_withdraws_and_does_not_retry_that_site():
    scheduler, clock = make(irm=trail_irm(), backtrack_range_m=35.0, backtrack_timeout_s=60.0,
                            backoff_s=5.0)
    scheduler.observe_link(100.0, 0.0, WEAK)
    clock.t += 59.999
    assert scheduler.tick() == []
    clock.t += 0.001
    actions = scheduler.tick()
    assert kinds(actions) == [WITHDRAWN, ClearGoal]
    assert actions[0].claim.x_m == 70.0
    assert scheduler.counters['backtrack_timeouts'] == 1 and scheduler.phase is Phase.BACKOFF
    clock.t += 5.0
    # The junction is out of reach now; the other junction is out of range: drop here.
    assert kinds(scheduler.observe_link(100.0, 0.0, WEAK)) == [INTENT, ProposeGoal]


def test_teammate_covering_the_backtrack_site_abandons_it():
    scheduler, _ = make(irm=trail_irm(), backtrack_range_m=35.0)
    scheduler.observe_link(100.0, 0.0, WEAK)
    actions = scheduler.observe_team(team([TeamIntent('spot2', 72.0, 0.0)]))
    assert kinds(actions) == [WITHDRAWN, ClearGoal, BackOff]
    assert scheduler.counters['skipped_for_teammate'] == 1


def test_own_radios_in_the_irm_count_as_own_coverage():
    scheduler, _ = make()
    scheduler.observe_team(TeamRecords((), (), (TeamRadio('spot1/radio0', 'spot1', 50.0,
                                                          0.0),)))
    assert scheduler.observe_link(55.0, 0.0, WEAK) == []
    assert scheduler.counters['skipped_own_coverage'] == 1


def test_replica_irm_records_drive_the_scheduler():
    from achord_comms_model.irm import IrmNodeType
    spot2 = irm_of('spot2')
    spot2.upsert_node('spot2/intent', IrmNodeType.RADIO_DEPLOYMENT_INTENT, (52.0, 0.0, 0.0),
                      label='spot2')
    replica = irm_of('spot1/ncds')
    replica.merge(spot2.delta_since(0))
    scheduler, _ = make()
    scheduler.observe_team(team_records(replica, 'spot1'))
    assert scheduler.observe_link(50.0, 0.0, WEAK) == []
    assert scheduler.counters['skipped_for_teammate'] == 1


# ----------------------------------------------------------------- dispenser
def test_jam_is_retried_once_then_the_next_slot_is_used():
    scheduler, clock = make()
    dropping(scheduler, clock)
    assert scheduler.on_result(0, DropResult.JAMMED) == [SendDrop(0, 2)]
    assert scheduler.on_result(0, DropResult.JAMMED) == [SendDrop(1, 1)]
    assert scheduler.slots.uses[0] is SlotUse.JAMMED
    assert kinds(scheduler.on_result(1, DropResult.OK)) == [DROPPED, ClearGoal]


def test_missing_reply_times_out_exactly_and_counts_as_a_jam():
    scheduler, clock = make(reply_timeout_s=2.0)
    dropping(scheduler, clock)
    clock.t += 1.999
    assert scheduler.tick() == []
    clock.t += 0.001
    assert scheduler.tick() == [SendDrop(0, 2)]
    clock.t += 2.0
    assert scheduler.tick() == [SendDrop(1, 1)]
    assert scheduler.counters['timeouts'] == 2


def test_drop_the_line_could_not_carry_is_no_attempt_and_withdraws():
    scheduler, clock = make(backoff_s=5.0)
    dropping(scheduler, clock)
    assert kinds(scheduler.on_send_failed()) == [WITHDRAWN, ClearGoal]
    assert scheduler.phase is Phase.BACKOFF and scheduler.goal is None
    assert scheduler.slots.uses == (SlotUse.LOADED,) * 6
    assert scheduler.counters['drops_not_sent'] == 1 and scheduler.counters['timeouts'] == 0
    clock.t += 5.0
    scheduler.tick()
    clock.t += 1.0
    assert kinds(scheduler.observe_link(200.0, 0.0, WEAK)) == [INTENT, ProposeGoal]
    clock.t += 1.0
    assert scheduler.tick() == [SendDrop(0, 1)]  # the same slot, a first attempt again


def test_line_lost_after_an_unanswered_drop_ends_it_without_withdrawing():
    scheduler, clock = make(reply_timeout_s=2.0)
    dropping(scheduler, clock)
    clock.t += 2.0
    assert scheduler.tick() == [SendDrop(0, 2)]  # the first DROP went out: a radio may be down
    assert kinds(scheduler.on_send_failed()) == [ClearGoal]
    assert scheduler.phase is Phase.BACKOFF and scheduler.slots.uses[0] is SlotUse.LOADED
    assert scheduler.on_send_failed() == []  # nothing outstanding any more


def test_clock_going_back_keeps_the_time_left_on_the_reply_timeout_and_the_back_off():
    scheduler, clock = make(reply_timeout_s=2.0, backoff_s=5.0)
    dropping(scheduler, clock)
    clock.t -= 1000.0  # NTP step or sim time reset: the robot must not hold still 1000 s
    assert scheduler.tick() == []
    clock.t += 1.5
    assert scheduler.tick() == []
    clock.t += 0.5
    assert scheduler.tick() == [SendDrop(0, 2)]
    scheduler.on_send_failed()
    assert scheduler.phase is Phase.BACKOFF
    clock.t -= 500.0
    scheduler.tick()
    clock.t += 4.5
    scheduler.tick()
    assert scheduler.phase is Phase.BACKOFF
    clock.t += 0.5
    scheduler.tick()
    assert scheduler.phase is Phase.IDLE
    assert scheduler.counters['clock_jumps'] == 2


def test_clock_leaping_ahead_neither_times_a_drop_out_nor_writes_its_slot_off():
    scheduler, clock = make(reply_timeout_s=3.0, max_step_s=1.0)
    dropping(scheduler, clock)
    clock.t += 3600.0  # NTP step, resume from suspend, sim time fast-forwarded: no real wait
    assert scheduler.tick() == []
    clock.t += 3600.0
    assert scheduler.tick() == []  # each leap counts as max_step_s at most
    assert scheduler.counters['timeouts'] == 0 and scheduler.counters['clock_jumps'] == 2
    assert scheduler.slots.uses[0] is SlotUse.LOADED
    done = scheduler.on_result(0, DropResult.OK)  # the reply the leap did not wait for
    assert kinds(done) == [DROPPED, ClearGoal] and done[0].claim.stamp_s == clock.t


def test_clock_leaping_ahead_keeps_the_rest_of_the_reply_timeout_but_one_step():
    scheduler, clock = make(reply_timeout_s=2.0, max_step_s=1.0)
    dropping(scheduler, clock)
    clock.t += 3600.0  # counts as 1 s
    assert scheduler.tick() == []
    clock.t += 0.5
    assert scheduler.tick() == []
    clock.t += 0.5
    assert scheduler.tick() == [SendDrop(0, 2)]


def test_clock_leaping_ahead_does_not_cut_the_hold_short():
    scheduler, clock = make(intent_hold_s=3.0, max_step_s=1.0)
    announced(scheduler, clock)
    clock.t += 3600.0
    assert scheduler.tick() == []  # a teammate's conflicting intent still has time to come
    for _ in range(3):
        clock.t += 0.5
        assert scheduler.tick() == []
    clock.t += 0.5
    assert scheduler.tick() == [SendDrop(0, 1)]


def test_clock_leaping_ahead_does_not_give_a_backtrack_up():
    scheduler, clock = make(irm=trail_irm(), backtrack_range_m=35.0, backtrack_timeout_s=60.0,
                            max_step_s=1.0)
    scheduler.observe_link(100.0, 0.0, WEAK)
    assert scheduler.phase is Phase.BACKTRACKING
    clock.t += 3600.0
    assert scheduler.tick() == [] and scheduler.phase is Phase.BACKTRACKING
    assert scheduler.counters['backtrack_timeouts'] == 0


def test_clock_leaping_ahead_does_not_expire_every_teammate_intent_at_once():
    scheduler, clock = make(claim_window_s=30.0, max_step_s=1.0)
    scheduler.observe_team(team([TeamIntent('spot2', 52.0, 0.0)]))
    clock.t += 3600.0
    assert scheduler.observe_link(50.0, 0.0, WEAK) == []  # 1 s of its window gone, not 3600
    for _ in range(29):
        clock.t += 1.0
        assert scheduler.observe_link(50.0, 0.0, WEAK) == []
    clock.t += 0.5
    assert kinds(scheduler.observe_link(50.0, 0.0, WEAK)) == [INTENT, ProposeGoal]


def test_ok_after_the_timeout_finishes_the_drop_or_is_announced_after_it():
    scheduler, clock = make(reply_timeout_s=2.0)
    dropping(scheduler, clock)
    clock.t += 2.0
    assert scheduler.tick() == [SendDrop(0, 2)]
    done = scheduler.on_late_drop(0)  # the first DROP's OK, late: the radio is down
    assert kinds(done) == [DROPPED, ClearGoal] and done[0].slot == 0
    assert scheduler.phase is Phase.IDLE and scheduler.slots.uses[0] is SlotUse.USED
    assert scheduler.on_result(0, DropResult.EMPTY) == []  # the retry found the slot empty
    # A drop given up on slot 1 after two timeouts, then slot 2 dropped; slot 1's OK comes last.
    clock.t += 100.0
    announced(scheduler, clock, x=300.0)
    clock.t += 1.0
    assert scheduler.tick() == [SendDrop(1, 1)]
    for _ in range(2):
        clock.t += 2.0
        scheduler.tick()
    assert scheduler.on_result(2, DropResult.OK)[0].slot == 2
    clock.t += 1.0
    late = scheduler.on_late_drop(1)
    assert kinds(late) == [DROPPED] and (late[0].slot, late[0].claim.x_m) == (1, 300.0)
    assert scheduler.slots.uses[:3] == (SlotUse.USED,) * 3
    assert scheduler.counters['drops'] == 3 and scheduler.counters['late_drops'] == 2
    assert scheduler.on_late_drop(9) == []


def test_reply_for_another_slot_or_when_idle_is_counted_and_ignored():
    scheduler, clock = make()
    assert scheduler.on_result(0, DropResult.OK) == []
    dropping(scheduler, clock)
    assert scheduler.on_result(3, DropResult.OK) == []
    assert scheduler.counters['unexpected_replies'] == 2
    assert scheduler.phase is Phase.DROPPING


def test_all_slots_jammed_withdraws_says_empty_once_and_never_proposes_again():
    scheduler, clock = make(slots=2)
    dropping(scheduler, clock)
    scheduler.on_result(0, DropResult.JAMMED)
    scheduler.on_result(0, DropResult.JAMMED)
    scheduler.on_result(1, DropResult.JAMMED)
    last = scheduler.on_result(1, DropResult.JAMMED)
    assert kinds(last) == [WITHDRAWN, ClearGoal, Exhausted]
    assert scheduler.phase is Phase.EXHAUSTED and scheduler.empty
    for x in (500.0, 600.0):
        clock.t += 100.0
        assert scheduler.observe_link(x, 0.0, -5.0) == []
        assert scheduler.observe_pose(x, 0.0) == [] and scheduler.tick() == []
    assert scheduler.goal is None and scheduler.counters['exhausted'] == 1


def test_last_radio_dropped_announces_it_and_says_empty_once():
    scheduler, clock = make(slots=1)
    dropping(scheduler, clock)
    assert kinds(scheduler.on_result(0, DropResult.OK)) == [DROPPED, ClearGoal, Exhausted]
    assert scheduler.tick() == [] and scheduler.observe_link(500.0, 0.0, WEAK) == []


def test_dispenser_reporting_every_slot_empty_exhausts_at_the_next_tick():
    scheduler, _ = make(slots=2)
    scheduler.slots.sync([1, 1])
    assert scheduler.tick() == [Exhausted()]
    assert scheduler.tick() == [] and scheduler.observe_link(500.0, 0.0, WEAK) == []


def test_backtracking_robot_whose_dispenser_turns_out_empty_gives_the_goal_up():
    scheduler, _ = make(irm=trail_irm(), backtrack_range_m=35.0, slots=1)
    scheduler.observe_link(100.0, 0.0, WEAK)
    scheduler.slots.sync([1])
    assert kinds(scheduler.tick()) == [WITHDRAWN, ClearGoal, Exhausted]


# ----------------------------------------------------------------- config and inputs
def test_non_finite_position_is_refused():
    scheduler, _ = make()
    with pytest.raises(ValueError, match='must be numbers'):
        scheduler.observe_link(math.nan, 0.0, WEAK)
    with pytest.raises(ValueError, match='must be finite'):
        scheduler.observe_pose(0.0, math.inf)


@pytest.mark.parametrize('kwargs, message', [
    ({'comms_floor_snr_db': 23.0}, 'comms_floor_snr_db = 23.0 must be less than '
                                   'drop_below_snr_db = 23.0'),
    ({'site_min_snr_db': -1.0}, 'site_min_snr_db = -1.0 must be at least comms_floor'),
    ({'backtrack_range_m': -1.0}, 'backtrack_range_m = -1.0, expected a value >= 0'),
    ({'reply_timeout_s': 0.0}, 'reply_timeout_s = 0.0, expected > 0'),
    ({'max_coverage_overlap': 1.5}, 'max_coverage_overlap = 1.5, expected a fraction'),
    ({'intent_hold_s': math.inf}, 'intent_hold_s = inf, expected a finite number'),
    ({'slots': 0}, 'slots = 0, expected an integer 1..255'),
])
def test_bad_config_is_refused_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as raised:
        DropSchedulerConfig(**kwargs)
    assert message in str(raised.value)


@pytest.mark.parametrize('seed', [1, 2, 3, 4])
def test_against_the_simulated_dispenser_every_slot_ends_used_or_jammed(seed):
    """A robot walking away from base drops until the dispenser is empty; bytes only."""
    print(f'seed {seed}')
    rng = random.Random(seed)
    device = SimulatedDispenser(rng=random.Random(seed), jam_probability=0.4)
    scheduler, clock = make()
    x = 0.0
    for _ in range(4000):
        clock.t += 0.5
        x += 1.0
        actions = scheduler.observe_link(x, 0.0, rng.uniform(3.0, 19.0))
        while actions:
            action = actions.pop(0)
            if isinstance(action, SendDrop):
                wire = device.feed(encode(request(Command.DROP, tag=1, slot=action.slot)))
                actions += scheduler.on_result(action.slot, result_of(decode_frame(wire)))
        if scheduler.phase is Phase.EXHAUSTED:
            break
    assert scheduler.phase is Phase.EXHAUSTED
    uses = scheduler.slots.uses
    assert all(use in (SlotUse.USED, SlotUse.JAMMED) for use in uses)
    assert uses.count(SlotUse.USED) == device.counters['drops'] == scheduler.counters['drops']
    # No two radios (base at the origin included) share half their coverage.
    positions = sorted(p[0] for p in scheduler.radios)
    assert all(b - a > HALF_OVERLAP_M - 0.01 for a, b in zip(positions, positions[1:]))
