"""Perception sees how far the tunnels go and counts the branches where it stands."""

from achord_sim.perception import perceive
from achord_sim.tunnel_world import world_from_dict

# A T with 10 m waypoints: junction j at (40, 0); a branch north to (40, 30); east to 100 m.
WORLD = world_from_dict({
    'base': [0, 1], 'tunnel_width_m': 4.0, 'start': 'portal',
    'nodes': {'portal': [0, 0], 'j': [40, 0], 'east': [100, 0], 'north': [40, 30]},
    'edges': [['portal', 'j'], ['j', 'east'], ['j', 'north']]}, frontier_step_m=10.0)


def test_at_a_junction_every_branch_opens():
    view = perceive(WORLD, (40.0, 1.0))
    assert view.node == 'j' and view.branches == 3 and view.at_junction
    assert sorted(view.openings) == [(30.0, 0.0), (40.0, 10.0), (50.0, 0.0)]


def test_at_a_dead_end_only_the_way_back_opens():
    view = perceive(WORLD, (40.0, 29.0))
    assert (view.node, view.branches, view.at_junction) == ('north', 1, False)
    assert view.openings == ((40.0, 20.0),)


def test_on_a_plain_stretch_the_view_ends_at_the_farthest_waypoint_in_range_each_way():
    view = perceive(WORLD, (65.0, 0.0))
    assert (view.node, view.branches, view.at_junction) == (None, 2, False)
    assert sorted(view.openings) == [(50.0, 0.0), (80.0, 0.0)]
    on_a_waypoint = perceive(WORLD, (70.0, 0.0))
    assert sorted(on_a_waypoint.openings) == [(60.0, 0.0), (80.0, 0.0)]


def test_the_next_opening_is_in_view_before_the_one_ahead_is_reached():
    # Driving to the waypoint at 10 m, the robot counts it visited 3 m before it (the IRM's
    # visit radius); by then the view must already hold the next one, or exploration stops.
    assert (20.0, 0.0) in perceive(WORLD, (7.0, 0.0)).openings


def test_openings_beyond_range_are_not_seen():
    view = perceive(WORLD, (65.0, 0.0), sensing_range_m=4.0)
    assert view.openings == ()
    assert perceive(WORLD, (65.0, 0.0), sensing_range_m=5.0).openings == (
        (70.0, 0.0), (60.0, 0.0))


def test_openings_behind_rock_are_not_seen():
    # A sharp bend in a narrow tunnel: near the bend node, the far end of the other tunnel
    # is in range but the straight line to it cuts through the rock of the corner.
    bend = world_from_dict({
        'base': [0, 0], 'tunnel_width_m': 0.5, 'start': 'a',
        'nodes': {'a': [0, 0], 'b': [12, 0], 'c': [0, 6]},
        'edges': [['a', 'b'], ['b', 'c']]}, frontier_step_m=20.0)
    view = perceive(bend, (10.5, 0.0))
    assert view.node == 'b' and view.branches == 2
    assert view.openings == ((0.0, 0.0),)
    assert perceive(bend, (12.0, 0.0)).openings == ((0.0, 0.0), (0.0, 6.0))
