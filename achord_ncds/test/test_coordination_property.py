"""
Property: two robots that want to drop at the same spot drop exactly one radio there.

Each robot runs on its own clock (1000 s apart: stamps are never compared); its claims reach
the other robot's IRM replica after a delay shorter than the intent hold, as IRM records
(INTENT -> intent node, DROPPED -> intent tombstoned + radio node, WITHDRAWN -> intent
tombstoned). Whatever the start times and delays, one robot drops and the other gives way
(by withdrawing or by not announcing at all). Hypothesis runs derandomized, so the run is
reproducible; on failure it prints the shrunk example.
"""

from achord_ncds.deployment_coordination import ClaimKind, TeamIntent, TeamRadio
from achord_ncds.drop_scheduler import Announce, DropScheduler, DropSchedulerConfig, SendDrop
from achord_ncds.drop_site import TeamRecords
from achord_ncds.slots import DropResult
from hypothesis import given, settings, strategies as st

STEP_S = 0.01
HOLD_S = 1.0
OFFSET_S = {'spot1': 0.0, 'spot2': 1000.0}


class Clock:
    """A robot's own clock: the shared simulation time plus its offset."""

    def __init__(self, world, offset_s):
        self.world, self.offset_s = world, offset_s

    def __call__(self):
        return self.world[0] + self.offset_s


class View:
    """What one robot's IRM replica holds about the other robot."""

    def __init__(self):
        self.intents, self.radios = {}, {}

    def apply(self, claim, slot):
        if claim.kind is ClaimKind.INTENT:
            self.intents[claim.robot] = TeamIntent(claim.robot, claim.x_m, claim.y_m)
        else:
            self.intents.pop(claim.robot, None)
        if claim.kind is ClaimKind.DROPPED:
            radio = f'{claim.robot}/radio{slot}'
            self.radios[radio] = TeamRadio(radio, claim.robot, claim.x_m, claim.y_m)

    def records(self):
        return TeamRecords(tuple(self.intents.values()), tuple(self.radios.values()), ())


@settings(max_examples=150, derandomize=True, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.floats(0.0, 0.9 * HOLD_S),
       st.floats(0.0, 0.9 * HOLD_S), st.floats(0.0, 10.0))
def test_exactly_one_radio_is_dropped(start_a, start_b, delay_ab, delay_ba, offset_m):
    world = [0.0]
    config = DropSchedulerConfig(intent_hold_s=HOLD_S)
    names = ('spot1', 'spot2')
    robots = {n: DropScheduler(config, n, now=Clock(world, OFFSET_S[n])) for n in names}
    views = {n: View() for n in names}
    starts = dict(zip(names, (start_a, start_b)))
    delays = {'spot1': delay_ab, 'spot2': delay_ba}
    positions = {'spot1': 50.0, 'spot2': 50.0 + offset_m}
    in_flight = []  # (delivery time, receiver, claim, slot)
    dropped = []

    def carry_out(name, actions):
        for action in actions:
            if isinstance(action, Announce):
                other = next(n for n in names if n != name)
                in_flight.append((world[0] + delays[name], other, action.claim, action.slot))
                if action.claim.kind is ClaimKind.DROPPED:
                    dropped.append(action.claim)
            elif isinstance(action, SendDrop):
                carry_out(name, robots[name].on_result(action.slot, DropResult.OK))

    for step in range(int(12.0 / STEP_S)):
        world[0] = step * STEP_S
        for item in [i for i in in_flight if i[0] <= world[0]]:
            in_flight.remove(item)
            _, receiver, claim, slot = item
            views[receiver].apply(claim, slot)
            carry_out(receiver, robots[receiver].observe_team(views[receiver].records()))
        for name, robot in robots.items():
            if world[0] >= starts[name]:
                carry_out(name, robot.observe_link(positions[name], 0.0, 15.0))
            else:
                carry_out(name, robot.tick())
    assert len(dropped) == 1, dropped
    assert sum(r.counters['skipped_for_teammate'] for r in robots.values()) >= 1
