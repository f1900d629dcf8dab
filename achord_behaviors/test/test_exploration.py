"""Frontier exploration on the IRM replica: cost, claims, spreading out, hysteresis, the end."""

from achord_behaviors.exploration import ExplorationConfig, Explorer
from achord_comms_model.irm import Irm, IrmConfig, IrmNodeType
from behaviors_testing import BC, Clock, frontier
import pytest

ME = 'spot2'


def junction(clock):
    """
    Return an IRM of a T junction with a frontier at the end of each branch.

    base (0,0) - bc/0 (10,0) - bc/j (20,0); from the junction a north branch bc/n (20,10)
    and a south branch bc/s (20,-10); frontiers at (20,14) and (20,-15).
    """
    irm = Irm(origin='test', now_ns=clock.ns, config=IrmConfig(max_future_skew_s=1e8))
    irm.upsert_node('base', IrmNodeType.BASE, (0.0, 0.0, 0.0))
    for name, pos in (('bc/0', (10.0, 0.0, 0.0)), ('bc/j', (20.0, 0.0, 0.0)),
                      ('bc/n', (20.0, 10.0, 0.0)), ('bc/s', (20.0, -10.0, 0.0))):
        irm.upsert_node(name, BC, pos)
    for a, b in (('base', 'bc/0'), ('bc/0', 'bc/j'), ('bc/j', 'bc/n'), ('bc/j', 'bc/s')):
        irm.upsert_edge(a, b)
    frontier(irm, 'frontier/20_14', (20.0, 14.0, 0.0), attach='bc/n')
    frontier(irm, 'frontier/20_-15', (20.0, -15.0, 0.0), attach='bc/s')
    return irm


def make(irm=None, pose=(20.0, 0.0), **config):
    clock = Clock()
    irm = irm if irm is not None else junction(clock)
    explorer = Explorer(ExplorationConfig(robot_id=ME, **config), now=clock, irm=irm)
    if pose is not None:
        explorer.observe_pose(pose)
    explorer.irm_changed()
    return explorer, clock, irm


def test_picks_the_frontier_with_the_lowest_travel_cost_and_claims_it_once():
    explorer, _, _ = make()
    step = explorer.step()
    assert (step.goal.id, step.goal.cost_m, step.reason, step.changed) == (
        'frontier/20_14', 14.0, 'chosen', True)
    assert step.claim.frontier_id == 'frontier/20_14'
    again = explorer.step()
    assert (again.goal.id, again.claim, again.reason, again.changed) == (
        'frontier/20_14', None, 'kept', False)


def test_travel_cost_follows_the_graph_not_the_straight_line():
    clock = Clock()
    irm = junction(clock)
    # 4 m away in a straight line but 60 m of driving (behind a wall).
    frontier(irm, 'frontier/24_0', (24.0, 0.0, 0.0))
    irm.upsert_edge('frontier/24_0', 'base', cost_m=40.0)
    irm.upsert_edge('bc/0', 'bc/j', cost_m=10.0)
    explorer, _, _ = make(irm)
    assert explorer.step().goal.id == 'frontier/20_14'


def test_unconnected_frontier_costs_the_straight_line():
    clock = Clock()
    irm = junction(clock)
    frontier(irm, 'frontier/31_0', (31.0, 0.0, 0.0))  # no edge: 11 m straight
    explorer, _, _ = make(irm)
    assert explorer.step().goal == explorer.goal
    assert (explorer.goal.id, explorer.goal.cost_m) == ('frontier/31_0', 11.0)


def test_skips_a_teammates_claim_until_it_is_older_than_the_timeout_by_the_local_clock():
    clock = Clock()
    irm = junction(clock)
    frontier(irm, 'frontier/20_14', (20.0, 14.0, 0.0), attach='bc/n', label='spot3')
    explorer, clock, _ = make(irm, claim_timeout_s=30.0)
    assert explorer.teammate_claims() == {'frontier/20_14': 'spot3'}
    assert explorer.step().goal.id == 'frontier/20_-15'
    # The south frontier is visited: the north one is still claimed (30 s not over yet).
    irm.remove_node('frontier/20_-15')
    clock.t += 30.0
    explorer.irm_changed()
    step = explorer.step()
    assert (step.goal, step.reason) == (None, 'all_claimed')
    clock.t += 0.001
    step = explorer.step()
    assert (step.goal.id, step.claim.frontier_id) == ('frontier/20_14', 'frontier/20_14')


def test_frontiers_near_a_teammates_claim_are_penalised_so_robots_fan_out():
    clock = Clock()
    irm = junction(clock)
    frontier(irm, 'frontier/22_14', (22.0, 14.0, 0.0), attach='bc/n', label='spot1')
    explorer, _, _ = make(irm, spread_radius_m=10.0, spread_penalty_m=50.0)
    step = explorer.step()
    # North (14 m + 50) loses to south (15 m), though it is nearer.
    assert (step.goal.id, step.goal.cost_m) == ('frontier/20_-15', 15.0)
    explorer, _, _ = make(junction(Clock()), spread_penalty_m=0.0)
    assert explorer.step().goal.id == 'frontier/20_14'


def test_keeps_its_goal_when_a_cheaper_frontier_appears():
    explorer, _, irm = make()
    explorer.step()
    frontier(irm, 'frontier/21_0', (21.0, 0.0, 0.0), attach='bc/j')
    explorer.irm_changed()
    assert explorer.step().goal.id == 'frontier/20_14'


def test_goal_gone_picks_again():
    explorer, _, irm = make()
    explorer.step()
    irm.remove_node('frontier/20_14')
    explorer.irm_changed()
    step = explorer.step()
    assert (step.goal.id, step.reason, step.changed) == ('frontier/20_-15', 'chosen', True)
    assert step.claim.frontier_id == 'frontier/20_-15'
    assert explorer.counters['goals_gone'] == 1


def test_concurrent_claim_by_a_smaller_robot_id_wins_and_we_yield():
    explorer, _, irm = make()
    explorer.step()
    frontier(irm, 'frontier/20_14', (20.0, 14.0, 0.0), attach='bc/n', label='spot1')
    explorer.irm_changed()
    step = explorer.step()
    assert step.goal.id == 'frontier/20_-15'
    assert explorer.counters['yielded_tie'] == 1


def test_concurrent_claim_by_a_larger_robot_id_loses_and_we_claim_once_more():
    explorer, _, irm = make()
    explorer.step()
    frontier(irm, 'frontier/20_14', (20.0, 14.0, 0.0), attach='bc/n', label='spot9')
    explorer.irm_changed()
    step = explorer.step()
    assert (step.goal.id, step.reason, step.claim.frontier_id) == (
        'frontier/20_14', 'kept', 'frontier/20_14')
    assert explorer.step().claim is None  # once: no fight
    assert explorer.counters['ties_won'] == 1


def test_an_expired_claim_on_our_goal_is_ignored():
    explorer, clock, irm = make(claim_timeout_s=10.0)
    explorer.step()
    frontier(irm, 'frontier/20_14', (20.0, 14.0, 0.0), attach='bc/n', label='spot1')
    explorer.irm_changed()
    clock.t += 10.5
    step = explorer.step()
    assert (step.goal.id, step.claim, step.reason) == ('frontier/20_14', None, 'kept')


def test_failed_claim_is_requested_again():
    explorer, _, _ = make()
    explorer.step()
    explorer.claim_failed('frontier/20_14')
    assert explorer.step().claim.frontier_id == 'frontier/20_14'
    explorer.claim_failed('frontier/other')  # not our goal: nothing
    assert explorer.step().claim is None


def test_a_frontier_visited_before_we_reach_it_is_still_driven_to():
    explorer, _, irm = make(base_position=(1.0, 2.0))
    assert explorer.step().goal.id == 'frontier/20_14'
    for name in ('frontier/20_14', 'frontier/20_-15'):
        irm.remove_node(name)
    explorer.irm_changed()
    step = explorer.step()
    assert (step.goal.id, step.reason, step.changed, step.claim) == (
        'frontier/20_14', 'reaching', False, None)
    explorer.observe_pose((20.0, 12.5))
    assert explorer.step().goal.label == 'explored'


def test_no_frontier_left_goes_to_the_base_and_new_frontiers_are_taken_again():
    explorer, _, irm = make(base_position=(1.0, 2.0))
    explorer.step()
    for name in ('frontier/20_14', 'frontier/20_-15'):
        irm.remove_node(name)
    explorer.irm_changed()
    explorer.observe_pose((20.0, 13.0))  # where the frontier was: seen all there is
    step = explorer.step()
    assert (step.goal.label, step.goal.position, step.goal.frontier, step.claim) == (
        'explored', (1.0, 2.0, 0.0), False, None)
    assert explorer.counters['explored'] == 1
    frontier(irm, 'frontier/10_5', (10.0, 5.0, 0.0), attach='bc/0')
    explorer.irm_changed()
    assert explorer.step().goal.id == 'frontier/10_5'


def test_after_the_exploration_time_the_robot_heads_for_the_base_with_what_it_found():
    explorer, clock, _ = make(base_position=(1.0, 2.0), explore_for_s=100.0)
    assert explorer.step().goal.id == 'frontier/20_14'
    clock.t += 99.9
    assert explorer.step().reason == 'kept'
    clock.t += 0.1
    step = explorer.step()
    assert (step.goal.label, step.goal.position, step.goal.frontier, step.reason,
            step.changed) == ('mission_over', (1.0, 2.0, 0.0), False, 'time_up', True)
    assert explorer.step().changed is False
    assert explorer.counters['time_up'] == 1


def test_no_goal_before_any_frontier_or_without_a_pose():
    clock = Clock()
    empty = Irm(origin='test', now_ns=clock.ns)
    explorer = Explorer(ExplorationConfig(robot_id=ME), now=clock, irm=empty)
    explorer.observe_pose((0.0, 0.0))
    assert (explorer.step().goal, explorer.step().reason) == (None, 'no_frontiers_yet')
    explorer, _, _ = make(pose=None)
    assert (explorer.step().goal, explorer.step().reason) == (None, 'no_pose')


def test_our_own_label_is_not_a_teammates_claim():
    clock = Clock()
    irm = junction(clock)
    frontier(irm, 'frontier/20_14', (20.0, 14.0, 0.0), attach='bc/n', label=ME)
    explorer, _, _ = make(irm)
    assert explorer.teammate_claims() == {}
    assert explorer.step().goal.id == 'frontier/20_14'


@pytest.mark.parametrize('kwargs, message', [
    ({'robot_id': ''}, 'robot_id must not be empty'),
    ({'claim_timeout_s': 0.0}, 'claim_timeout_s = 0.0'),
    ({'spread_radius_m': -1.0}, 'spread_radius_m = -1.0'),
    ({'explore_for_s': -1.0}, 'explore_for_s = -1.0'),
    ({'base_position': (1.0,)}, 'base_position has 1 coordinates'),
])
def test_bad_config_is_rejected(kwargs, message):
    values = {'robot_id': ME, **kwargs}
    with pytest.raises(ValueError, match=message.replace('(', r'\(')):
        ExplorationConfig(**values)
