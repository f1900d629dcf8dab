"""SteadyClock: the timers' time follows the clock without its jumps back or ahead."""

import math

from achord_ncds.steady_clock import SteadyClock
import pytest


class Clock:
    def __init__(self, t):
        self.t = t

    def __call__(self):
        return self.t


def test_follows_the_clock_from_its_first_reading():
    clock = Clock(500.0)
    steady = SteadyClock(clock, max_step_s=1.0)
    assert steady() == 500.0
    clock.t += 0.25
    assert steady() == 500.25 and steady.jumps == 0


def test_a_step_back_counts_as_no_time_and_a_leap_ahead_as_the_bound():
    clock = Clock(500.0)
    steady = SteadyClock(clock, max_step_s=1.0)
    steady()
    clock.t -= 100.0
    assert steady() == 500.0
    clock.t += 0.5
    assert steady() == 500.5
    clock.t += 3600.0
    assert steady() == 501.5
    clock.t += 1.0  # a step of exactly the bound is no jump
    assert steady() == 502.5 and steady.jumps == 2


def test_unbounded_by_default_only_steps_back_are_taken_out():
    clock = Clock(0.0)
    steady = SteadyClock(clock)
    steady()
    clock.t += 3600.0
    assert steady() == 3600.0 and steady.jumps == 0


@pytest.mark.parametrize('bound', [0.0, -1.0, math.nan])
def test_a_bound_that_is_not_positive_is_refused(bound):
    with pytest.raises(ValueError, match='max_step_s'):
        SteadyClock(Clock(0.0), max_step_s=bound)
