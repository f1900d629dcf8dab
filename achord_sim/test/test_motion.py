"""Robots drive their route as scripted until a behaviour turns them round, then resume."""

from achord_sim.motion import Heading, Leg, Mode, RouteMotion
from achord_sim.world import Route
import pytest

TUNNEL = Route(waypoints=((0.0, 0.0), (100.0, 0.0), (100.0, 50.0)), speed_m_s=10.0,
               start_s=5.0, dwell_s=2.0)


def test_without_behaviour_states_the_robot_drives_its_scripted_route():
    motion = RouteMotion(TUNNEL)
    for t in [0.0, 3.0, 5.0, 7.5, 10.0, 18.0, 20.0, 21.0, 22.0, 25.0, 30.0, 36.9, 37.0, 50.0]:
        assert motion.step(t) == pytest.approx(TUNNEL.position(t)), t
    state = motion.state()
    assert (state.mode, state.leg, state.heading) == (Mode.SCRIPTED, Leg.DONE, Heading.STOPPED)


def test_large_steps_carry_the_leftover_time_across_the_turn():
    motion = RouteMotion(TUNNEL)
    assert motion.step(24.0) == pytest.approx(TUNNEL.position(24.0))  # out, dwell, back in one


def test_returning_reverses_along_the_path_at_route_speed():
    motion = RouteMotion(TUNNEL)
    assert motion.step(18.0) == pytest.approx((100.0, 30.0))
    change = motion.behavior_state('RETURNING')
    assert change is not None and change.summary == 'turns back towards the base'
    assert change.state.heading is Heading.INWARD
    assert motion.step(20.0) == pytest.approx((100.0, 10.0))
    assert motion.step(22.0) == pytest.approx((90.0, 0.0))  # round the corner, same path


def test_returning_is_clamped_at_the_start_and_exploring_heads_out_from_there():
    motion = RouteMotion(TUNNEL)
    motion.step(10.0)  # 50 m out
    motion.behavior_state('RETURNING')
    assert motion.step(100.0) == (0.0, 0.0)
    assert motion.state().heading is Heading.STOPPED
    change = motion.behavior_state('EXPLORING')
    assert change is not None and change.summary == 'heads out again'
    assert motion.step(103.0) == pytest.approx((30.0, 0.0))


def test_exploring_resumes_the_route_from_where_the_robot_is():
    motion = RouteMotion(TUNNEL)
    motion.step(14.0)                        # 90 m out
    motion.behavior_state('RETURNING')
    motion.step(17.0)                        # back to 60 m
    motion.behavior_state('EXPLORING')
    assert motion.step(19.0) == pytest.approx((80.0, 0.0))
    assert motion.step(26.0) == pytest.approx((100.0, 50.0))  # end of the path, clamped
    assert motion.state().leg is Leg.DWELL
    assert motion.step(28.0) == pytest.approx((100.0, 50.0))  # the whole dwell, then back
    assert motion.step(29.0) == pytest.approx((100.0, 40.0))


def test_a_robot_on_its_way_home_keeps_going_home_after_exploring():
    motion = RouteMotion(TUNNEL)
    motion.step(25.0)                        # on the back leg at (100, 20)
    assert motion.behavior_state('RETURNING').summary == 'keeps heading back towards the base'
    motion.step(26.0)
    motion.behavior_state('EXPLORING')
    assert motion.state().heading is Heading.INWARD
    assert motion.step(27.0) == pytest.approx((100.0, 0.0))
    assert motion.step(1000.0) == (0.0, 0.0) and motion.state().leg is Leg.DONE


def test_leaving_the_far_end_early_still_owes_the_rest_of_the_dwell():
    motion = RouteMotion(TUNNEL)
    motion.step(21.0)                        # 1 s into the 2 s dwell
    motion.behavior_state('RETURNING')
    motion.step(22.0)
    assert motion.position == pytest.approx((100.0, 40.0))
    motion.behavior_state('EXPLORING')
    assert motion.step(23.0) == pytest.approx((100.0, 50.0))
    assert motion.step(24.0) == pytest.approx((100.0, 50.0))  # dwelling the second left
    assert motion.step(25.0) == pytest.approx((100.0, 40.0))


def test_waiting_holds_the_position():
    motion = RouteMotion(TUNNEL)
    motion.step(10.0)
    assert motion.behavior_state('WAITING').summary == 'holds its position'
    assert motion.step(20.0) == pytest.approx((50.0, 0.0))


def test_nothing_moves_before_the_start_nor_when_time_goes_backwards():
    motion = RouteMotion(TUNNEL)
    motion.behavior_state('EXPLORING')
    assert motion.step(4.0) == (0.0, 0.0)
    assert motion.step(10.0) == pytest.approx((50.0, 0.0))
    assert motion.step(8.0) == pytest.approx((50.0, 0.0))
    assert motion.step(10.5) == pytest.approx((55.0, 0.0))  # only the new time counts


def test_repeated_and_unknown_states_change_nothing_and_unknown_ones_are_counted():
    motion = RouteMotion(TUNNEL)
    assert motion.behavior_state('EXPLORING') is not None
    assert motion.behavior_state('EXPLORING') is None
    for text in ('DANCING', '', 'returning'):
        assert motion.behavior_state(text) is None
    state = motion.state()
    assert (state.mode, state.states_received, state.unknown_states) == (Mode.EXPLORING, 5, 3)


def test_a_one_point_route_stays_put():
    motion = RouteMotion(Route(waypoints=((3.0, 4.0),), speed_m_s=1.0))
    motion.behavior_state('RETURNING')
    assert motion.step(10.0) == (3.0, 4.0)
    motion.behavior_state('EXPLORING')
    assert motion.step(20.0) == (3.0, 4.0)
