"""
Property: two robots that want to drop at the same spot drop exactly one radio there.

Each robot decides on its own clock tick; claims reach the other robot after a delay shorter
than the intent hold. Whatever the start times and delays, one robot drops and the other gives
way (by backing off or by not announcing at all). Hypothesis runs derandomized, so the run is
reproducible; on failure it prints the shrunk example.
"""

from achord_ncds.drop_scheduler import (Announce, DropScheduler, DropSchedulerConfig, SendDrop)
from achord_ncds.slots import DropResult
from hypothesis import given, settings, strategies as st

STEP_S = 0.01
HOLD_S = 1.0


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


@settings(max_examples=150, derandomize=True, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.floats(0.0, 0.9 * HOLD_S),
       st.floats(0.0, 3.0), st.sampled_from([('spot1', 'spot2'), ('spot2', 'spot1')]))
def test_exactly_one_radio_is_dropped(start_a, start_b, delay_s, offset_m, names):
    clock = Clock()
    config = DropSchedulerConfig(intent_hold_s=HOLD_S)
    robots = {name: DropScheduler(config, name, now=clock) for name in names}
    starts = dict(zip(names, (start_a, start_b)))
    positions = {names[0]: 50.0, names[1]: 50.0 + offset_m}
    in_flight = []  # (delivery time, receiver, claim)
    dropped = []

    def carry_out(name, actions):
        for action in actions:
            if isinstance(action, Announce):
                other = next(n for n in names if n != name)
                in_flight.append((clock.t + delay_s, other, action.claim))
                if action.claim.kind.name == 'DROPPED':
                    dropped.append(action.claim)
            elif isinstance(action, SendDrop):
                carry_out(name, robots[name].on_result(action.slot, DropResult.OK))

    for step in range(int(12.0 / STEP_S)):
        clock.t = step * STEP_S
        for item in [i for i in in_flight if i[0] <= clock.t]:
            in_flight.remove(item)
            carry_out(item[1], robots[item[1]].observe_claim(item[2]))
        for name, robot in robots.items():
            if clock.t >= starts[name]:
                carry_out(name, robot.observe_link(positions[name], 0.0, 15.0))
            else:
                carry_out(name, robot.tick())
    assert len(dropped) == 1, dropped
