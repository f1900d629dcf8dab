"""
Property: the machine never switches between exploring and returning faster than the band allows.

For any sequence of backlog samples, arrivals (poses at the target), poses elsewhere and ticks
at any times, the mode (exploring or not) must follow a plain two-threshold reference exactly:
it turns back only on a sample at or above the upper threshold, resumes only on a sample below
the lower one, and nothing else (arrivals, timer ticks, samples inside the band) changes the
mode. No-progress target changes must be at least one timeout apart, and happen only after
waiting. Hypothesis runs derandomized so the run is reproducible; on failure it prints the
shrunk example.
"""

from achord_behaviors.return_to_comms import (BehaviorState, Reason, ReturnToComms,
                                              ReturnToCommsConfig)
from behaviors_testing import Clock, corridor
from hypothesis import given, settings, strategies as st

UPPER, LOWER, TIMEOUT = 300_000, 200_000, 60.0

# Backlogs cluster around the thresholds so edges are hit often.
backlogs = st.one_of(
    st.sampled_from([0, LOWER - 1, LOWER, LOWER + 1, UPPER - 1, UPPER, UPPER + 1]),
    st.integers(min_value=0, max_value=2 * UPPER))
events = st.lists(st.tuples(
    st.sampled_from(['sample', 'sample', 'sample', 'arrive', 'away', 'tick']),
    st.floats(min_value=0.0, max_value=45.0, allow_nan=False),
    backlogs), max_size=80)


@settings(max_examples=300, derandomize=True, deadline=None)
@given(events)
def test_mode_follows_the_two_threshold_reference_and_timeouts_are_spaced(steps):
    clock = Clock(0.0)
    machine = ReturnToComms(ReturnToCommsConfig(upper_bytes=UPPER, lower_bytes=LOWER,
                                                timeout_s=TIMEOUT),
                            now=clock, irm=corridor(clock))
    machine.observe_pose((140.0, 0.0))
    returning = False  # the reference mode
    last_no_progress = None
    for kind, dt, backlog in steps:
        clock.t += dt
        before = machine.state
        if kind == 'sample':
            change = machine.observe_backlog(backlog)
            if not returning and backlog >= UPPER:
                returning = True
                last_no_progress = None
            elif returning and backlog < LOWER:
                returning = False
        elif kind == 'arrive':
            target = machine.target
            change = machine.observe_pose(target.position if target else (60.0, 0.0))
        elif kind == 'away':
            change = machine.observe_pose((140.0, 0.0))
        else:
            change = machine.tick()
        assert (machine.state is not BehaviorState.EXPLORING) == returning, (kind, backlog)
        if change is not None and change.reason is Reason.NO_PROGRESS:
            assert before is BehaviorState.WAITING
            if last_no_progress is not None:
                assert change.stamp_s - last_no_progress >= TIMEOUT
            last_no_progress = change.stamp_s
