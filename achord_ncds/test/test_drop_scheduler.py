"""The drop scheduler: when to drop, announcing and backing off, jams, timeouts, exhaustion."""

import math
import random

from achord_ncds.deployment_coordination import ClaimKind, DropClaim
from achord_ncds.dispenser_protocol import Command, decode_frame, encode, request
from achord_ncds.drop_scheduler import (Announce, BackOff, DropScheduler, DropSchedulerConfig,
                                        Exhausted, Phase, SendDrop)
from achord_ncds.simulated_dispenser import SimulatedDispenser
from achord_ncds.slots import DropResult, result_of, SlotUse
import pytest

WEAK, STRONG = 15.0, 25.0  # dB, either side of the 20 dB drop threshold


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


def make(**config):
    clock = Clock()
    return DropScheduler(DropSchedulerConfig(**config), 'spot1', now=clock), clock


def announced(scheduler, clock, x=50.0):
    actions = scheduler.observe_link(x, 0.0, WEAK)
    assert [type(a) for a in actions] == [Announce]
    return actions[0].claim


def dropping(scheduler, clock, x=50.0):
    announced(scheduler, clock, x)
    clock.t += 1.0
    actions = scheduler.tick()
    assert actions == [SendDrop(0, 1)]
    return actions


def test_strong_link_does_not_drop():
    scheduler, _ = make()
    assert scheduler.observe_link(50.0, 0.0, STRONG) == []
    assert scheduler.phase is Phase.IDLE


@pytest.mark.parametrize('snr, drops', [(20.0, False), (19.99, True), (0.0, True),
                                        (-0.01, False)])
def test_drops_only_between_the_comms_floor_and_the_threshold(snr, drops):
    scheduler, _ = make()
    actions = scheduler.observe_link(50.0, 0.0, snr)
    assert bool(actions) is drops


def test_weak_link_announces_an_intent_at_the_robot_position():
    scheduler, clock = make()
    claim = announced(scheduler, clock)
    assert claim == DropClaim('spot1', ClaimKind.INTENT, 50.0, 0.0, clock.t)
    assert scheduler.phase is Phase.ANNOUNCED
    assert scheduler.counters['intents'] == 1


def test_no_drop_within_min_spacing_of_the_base():
    scheduler, _ = make()
    assert scheduler.observe_link(9.99, 0.0, WEAK) == []
    assert scheduler.counters['blocked_by_spacing'] == 1
    assert scheduler.observe_link(10.0, 0.0, WEAK) != []


def test_drop_is_sent_exactly_when_the_intent_hold_ends():
    scheduler, clock = make()
    announced(scheduler, clock)
    clock.t += 0.999
    assert scheduler.tick() == []
    clock.t += 0.001
    assert scheduler.tick() == [SendDrop(0, 1)]
    assert scheduler.phase is Phase.DROPPING


def test_successful_drop_announces_the_radio_and_blocks_another_one_nearby():
    scheduler, clock = make()
    dropping(scheduler, clock)
    clock.t += 0.5
    actions = scheduler.on_result(0, DropResult.OK)
    assert actions == [Announce(DropClaim('spot1', ClaimKind.DROPPED, 50.0, 0.0, clock.t))]
    assert scheduler.phase is Phase.IDLE and (50.0, 0.0) in scheduler.radios
    assert scheduler.observe_link(55.0, 0.0, WEAK) == []
    assert scheduler.counters['drops'] == 1 and scheduler.slots.remaining == 5


def test_jam_is_retried_once_then_the_next_slot_is_used():
    scheduler, clock = make()
    dropping(scheduler, clock)
    assert scheduler.on_result(0, DropResult.JAMMED) == [SendDrop(0, 2)]
    assert scheduler.on_result(0, DropResult.JAMMED) == [SendDrop(1, 1)]
    assert scheduler.slots.uses[0] is SlotUse.JAMMED
    assert [type(a) for a in scheduler.on_result(1, DropResult.OK)] == [Announce]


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


def test_reply_for_another_slot_or_when_idle_is_counted_and_ignored():
    scheduler, clock = make()
    assert scheduler.on_result(0, DropResult.OK) == []
    dropping(scheduler, clock)
    assert scheduler.on_result(3, DropResult.OK) == []
    assert scheduler.counters['unexpected_replies'] == 2
    assert scheduler.phase is Phase.DROPPING


def test_earlier_intent_of_another_robot_during_the_hold_makes_this_robot_back_off():
    scheduler, clock = make()
    announced(scheduler, clock)
    other = DropClaim('spot2', ClaimKind.INTENT, 52.0, 0.0, clock.t - 0.2)
    assert scheduler.observe_claim(other) == [BackOff(other)]
    assert scheduler.phase is Phase.BACKOFF
    clock.t += 5.0
    scheduler.tick()
    assert scheduler.phase is Phase.IDLE
    # Still a recent nearby claim: no new intent here.
    assert scheduler.observe_link(50.0, 0.0, WEAK) == []
    assert scheduler.counters['blocked_by_claims'] == 1


def test_later_intent_of_another_robot_does_not_stop_this_one():
    scheduler, clock = make()
    announced(scheduler, clock)
    assert scheduler.observe_claim(
        DropClaim('spot2', ClaimKind.INTENT, 52.0, 0.0, clock.t + 0.1)) == []
    clock.t += 1.0
    assert scheduler.tick() == [SendDrop(0, 1)]


def test_radio_dropped_by_another_robot_long_ago_still_counts_for_spacing():
    scheduler, clock = make()
    scheduler.observe_claim(DropClaim('spot2', ClaimKind.DROPPED, 50.0, 0.0, clock.t - 500.0))
    assert scheduler.observe_link(55.0, 0.0, WEAK) == []
    assert scheduler.counters['blocked_by_spacing'] == 1


def test_all_slots_jammed_exhausts_and_stops_deciding():
    scheduler, clock = make(slots=2)
    dropping(scheduler, clock)
    scheduler.on_result(0, DropResult.JAMMED)
    scheduler.on_result(0, DropResult.JAMMED)
    scheduler.on_result(1, DropResult.JAMMED)
    assert scheduler.on_result(1, DropResult.JAMMED) == [Exhausted()]
    assert scheduler.phase is Phase.EXHAUSTED
    assert scheduler.observe_link(500.0, 0.0, WEAK) == []


def test_non_finite_position_is_refused():
    scheduler, _ = make()
    with pytest.raises(ValueError, match='must be numbers'):
        scheduler.observe_link(math.nan, 0.0, WEAK)


@pytest.mark.parametrize('kwargs, message', [
    ({'comms_floor_snr_db': 20.0}, 'comms_floor_snr_db = 20.0 must be less than '
                                   'drop_below_snr_db = 20.0'),
    ({'min_spacing_m': -1.0}, 'min_spacing_m = -1.0, expected a value >= 0'),
    ({'reply_timeout_s': 0.0}, 'reply_timeout_s = 0.0, expected > 0 s'),
    ({'intent_hold_s': math.inf}, 'intent_hold_s = inf, expected a finite number'),
    ({'slots': 0}, 'slots = 0, expected an integer 1..255'),
])
def test_bad_config_is_refused_naming_the_field(kwargs, message):
    with pytest.raises(ValueError) as raised:
        DropSchedulerConfig(**kwargs)
    assert message in str(raised.value)


@pytest.mark.parametrize('seed', [1, 2, 3, 4])
def test_against_the_simulated_dispenser_every_slot_ends_used_or_jammed(seed):
    """A robot walking away from base drops until the dispenser is exhausted; bytes only."""
    print(f'seed {seed}')
    rng = random.Random(seed)
    device = SimulatedDispenser(rng=random.Random(seed), jam_probability=0.4)
    scheduler, clock = make(min_spacing_m=10.0)
    x = 0.0
    for _ in range(2000):
        clock.t += 0.5
        x += 1.0
        actions = scheduler.observe_link(x, 0.0, rng.uniform(0.0, 19.0))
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
    # Radios are spaced at least min_spacing_m apart (base at the origin included).
    positions = sorted(p[0] for p in scheduler.radios)
    assert all(b - a >= 10.0 for a, b in zip(positions, positions[1:]))


def test_last_radio_dropped_announces_it_and_exhausts():
    scheduler, clock = make(slots=1)
    dropping(scheduler, clock)
    actions = scheduler.on_result(0, DropResult.OK)
    assert [type(a) for a in actions] == [Announce, Exhausted]
    assert scheduler.phase is Phase.EXHAUSTED


def test_claims_of_others_and_own_echoes_are_counted():
    scheduler, clock = make()
    scheduler.observe_claim(DropClaim('spot2', ClaimKind.INTENT, 0.0, 0.0, clock.t))
    scheduler.observe_claim(DropClaim('spot1', ClaimKind.INTENT, 0.0, 0.0, clock.t))
    assert scheduler.claim_counters == {'claims': 1, 'own_claims_ignored': 1}
