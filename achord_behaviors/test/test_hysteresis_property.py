"""
Property: the machine never switches between exploring and returning faster than the band allows.

For any sequence of backlog samples, arrivals and ticks at any times, the mode (exploring or
not) must follow a plain two-threshold reference exactly: it turns back only on a sample at or
above the upper threshold, resumes only on a sample below the lower one, and nothing else
(arrivals, timer ticks, samples inside the band) changes the mode. No-progress target changes
must be at least one timeout apart. Hypothesis runs derandomized so the run is reproducible;
on failure it prints the shrunk example.
"""

from achord_behaviors.checkpoints import Checkpoint
from achord_behaviors.return_to_comms import (BehaviorState, Reason, ReturnToComms,
                                              ReturnToCommsConfig)
from hypothesis import given, settings, strategies as st

UPPER, LOWER, TIMEOUT = 300_000, 200_000, 60.0
CHECKPOINTS = [Checkpoint(f'cp{i}', 20.0 * i, 20.0 + i, 5.0 * (6 - i)) for i in range(1, 6)]

# Backlogs cluster around the thresholds so edges are hit often.
backlogs = st.one_of(
    st.sampled_from([0, LOWER - 1, LOWER, LOWER + 1, UPPER - 1, UPPER, UPPER + 1]),
    st.integers(min_value=0, max_value=2 * UPPER))
events = st.lists(st.tuples(
    st.sampled_from(['sample', 'sample', 'sample', 'arrive', 'tick']),
    st.floats(min_value=0.0, max_value=45.0, allow_nan=False),
    backlogs), max_size=80)


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


@settings(max_examples=400, derandomize=True, deadline=None)
@given(events)
def test_mode_follows_the_two_threshold_reference_and_timeouts_are_spaced(steps):
    clock = Clock()
    machine = ReturnToComms(ReturnToCommsConfig(upper_bytes=UPPER, lower_bytes=LOWER,
                                                timeout_s=TIMEOUT),
                            now=clock, checkpoints=CHECKPOINTS)
    returning = False  # the reference mode
    last_no_progress = None
    for kind, dt, backlog in steps:
        clock.t += dt
        if kind == 'sample':
            change = machine.observe_backlog(backlog)
            if not returning and backlog >= UPPER:
                returning = True
                last_no_progress = None
            elif returning and backlog < LOWER:
                returning = False
        elif kind == 'arrive':
            change = machine.arrived()
        else:
            change = machine.tick()
        assert (machine.state is not BehaviorState.EXPLORING) == returning, (kind, backlog)
        if change is not None and change.reason is Reason.NO_PROGRESS:
            if last_no_progress is not None:
                assert change.stamp_s - last_no_progress >= TIMEOUT
            last_no_progress = change.stamp_s
