"""Robots drive along the tunnels to their newest goal at their speed and stop there."""

from achord_sim.motion import GoalMotion
from achord_sim.tunnel_world import world_from_dict
import pytest

# A T: junction j at (40, 0); east to (100, 0); a branch north to (40, 50).
WORLD = world_from_dict({
    'base': [0, 1], 'tunnel_width_m': 4.0, 'start': 'portal',
    'nodes': {'portal': [0, 0], 'j': [40, 0], 'east': [100, 0], 'north': [40, 50]},
    'edges': [['portal', 'j'], ['j', 'east'], ['j', 'north']]})


def test_without_a_goal_the_robot_waits_at_the_start():
    motion = GoalMotion(WORLD, speed_m_s=2.0)
    assert motion.step(100.0) == (0.0, 0.0)
    state = motion.state()
    assert (state.goal, state.moving, state.travelled_m) == (None, False, 0.0)


def test_the_robot_drives_round_the_junction_to_its_goal_and_stops_there():
    motion = GoalMotion(WORLD, speed_m_s=10.0)
    path = motion.set_goal((41.0, 30.0), now_s=0.0)  # projected onto the branch
    assert path == [(0.0, 0.0), (40.0, 0.0), (40.0, 30.0)]
    assert motion.step(2.0) == pytest.approx((20.0, 0.0))
    assert motion.step(5.0) == pytest.approx((40.0, 10.0))  # leftover time carried round
    assert motion.state().remaining_m == pytest.approx(20.0)
    assert motion.step(100.0) == pytest.approx((40.0, 30.0))
    state = motion.state()
    assert not state.moving and state.travelled_m == pytest.approx(70.0)
    assert state.goal == (40.0, 30.0) and state.goals_received == 1


def test_a_new_goal_replaces_the_old_one_from_where_the_robot_is():
    motion = GoalMotion(WORLD, speed_m_s=10.0)
    motion.set_goal((100.0, 0.0), now_s=0.0)
    motion.set_goal((40.0, 50.0), now_s=6.0)  # at (60, 0): back to j, then north
    assert motion.position == pytest.approx((60.0, 0.0))
    assert motion.step(8.0) == pytest.approx((40.0, 0.0))
    assert motion.step(9.0) == pytest.approx((40.0, 10.0))
    assert motion.state().travelled_m == pytest.approx(90.0)


def test_nothing_moves_before_the_start_nor_when_time_goes_backwards():
    motion = GoalMotion(WORLD, speed_m_s=5.0, start_s=4.0)
    motion.set_goal((100.0, 0.0), now_s=1.0)  # a goal before the start is kept
    assert motion.step(4.0) == (0.0, 0.0)
    assert motion.step(6.0) == pytest.approx((10.0, 0.0))
    assert motion.step(5.0) == pytest.approx((10.0, 0.0))
    assert motion.step(6.5) == pytest.approx((12.5, 0.0))  # only the new time counts


def test_a_goal_where_the_robot_is_changes_nothing():
    motion = GoalMotion(WORLD, speed_m_s=5.0)
    assert motion.set_goal((0.0, 0.0), now_s=0.0) == [(0.0, 0.0)]
    assert motion.step(10.0) == (0.0, 0.0) and not motion.state().moving


@pytest.mark.parametrize('kwargs', [{'speed_m_s': 0.0}, {'speed_m_s': float('nan')},
                                    {'speed_m_s': 1.0, 'start_s': -1.0}])
def test_bad_motions_are_refused(kwargs):
    with pytest.raises(ValueError):
        GoalMotion(WORLD, **kwargs)
