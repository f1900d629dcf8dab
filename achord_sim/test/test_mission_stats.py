"""The world's account: episodes, radios, checkpoints at the base, distances and routes."""

from achord_sim.mission_stats import (announcer_places, max_hops_to_base, MissionStats,
                                      STATE_EXPLORING, STATE_RETURNING, STATE_WAITING,
                                      TYPE_COMMS_CHECKPOINT)
import pytest

BREADCRUMB = 2


def _stats():
    return MissionStats(['spot1', 'spot2'], base=(0.0, 0.0))


def _episodes(stats, robot='spot1'):
    return stats.snapshot(0.0, {}, {})['robots'][robot]['rtc_episodes']


def test_an_episode_runs_from_returning_to_exploring_and_remembers_the_wait():
    stats = _stats()
    stats.on_behavior('spot1', STATE_EXPLORING, '', 0)
    stats.on_behavior('spot1', STATE_RETURNING, 'backlog_high', 1)
    stats.on_behavior('spot1', STATE_RETURNING, 'backlog_high', 1)  # the 1 Hz repeat
    stats.on_behavior('spot1', STATE_WAITING, 'arrived', 1)
    stats.on_behavior('spot1', STATE_EXPLORING, 'backlog_low', 1)
    stats.on_behavior('spot1', STATE_EXPLORING, 'backlog_low', 1)
    stats.on_behavior('spot1', STATE_RETURNING, 'backlog_high', 2)
    stats.on_behavior('spot1', STATE_EXPLORING, 'backlog_low', 2)
    assert _episodes(stats) == [
        {'episode': 1, 'reached_waiting': True, 'ended_by': 'backlog_low'},
        {'episode': 2, 'reached_waiting': False, 'ended_by': 'backlog_low'}]
    assert _episodes(stats, 'spot2') == []


def test_an_open_episode_ends_by_mission_end_and_a_seen_episode_does_not_restart():
    stats = _stats()
    stats.on_behavior('spot1', STATE_RETURNING, 'backlog_high', 3)
    stats.on_behavior('spot1', STATE_EXPLORING, 'backlog_low', 3)
    stats.on_behavior('spot1', STATE_RETURNING, 'backlog_high', 3)  # late repeat: same episode
    stats.on_behavior('spot1', STATE_WAITING, 'arrived', 3)         # after it ended: ignored
    stats.on_behavior('spot1', STATE_RETURNING, 'no_progress', 4)
    stats.on_behavior('spot1', STATE_WAITING, 'arrived', 4)
    assert _episodes(stats) == [
        {'episode': 3, 'reached_waiting': False, 'ended_by': 'backlog_low'},
        {'episode': 4, 'reached_waiting': True, 'ended_by': 'mission_end'}]


def test_a_newer_episode_closes_the_open_one():
    stats = _stats()
    stats.on_behavior('spot1', STATE_RETURNING, 'backlog_high', 1)
    stats.on_behavior('spot1', STATE_RETURNING, 'backlog_high', 2)
    assert [e['ended_by'] for e in _episodes(stats)] == ['new_episode', 'mission_end']


def test_radios_are_counted_per_robot_and_listed_with_where_they_fell():
    stats = _stats()
    assert stats.on_radio_placed('spot1/radio0', 'spot1', (40.0, 0.5), 12.0)
    assert not stats.on_radio_placed('spot1/radio0', 'spot1', (99.0, 0.0), 13.0)  # repeat
    assert stats.on_radio_placed('spot2/radio0', 'spot2', (90.0, 15.0), 30.0)
    assert stats.on_radio_removed('spot2/radio0', 40.0)
    assert not stats.on_radio_removed('spot2/radio0', 41.0)
    assert stats.live_radios() == {'spot1/radio0': (40.0, 0.5)}
    doc = stats.snapshot(50.0, {'delivered': 3}, {'spot1': 2})
    assert doc['robots']['spot1']['radios_dropped'] == 1
    assert doc['robots']['spot1']['radios'] == ['spot1/radio0']
    assert doc['robots']['spot2']['radios_dropped'] == 1
    assert doc['radios'] == [
        {'id': 'spot1/radio0', 'by': 'spot1', 'x': 40.0, 'y': 0.5, 't_s': 12.0,
         'removed_t_s': None},
        {'id': 'spot2/radio0', 'by': 'spot2', 'x': 90.0, 'y': 15.0, 't_s': 30.0,
         'removed_t_s': 40.0}]
    assert doc['relay'] == {'delivered': 3} and doc['t_s'] == 50.0
    assert doc['robots']['spot1']['max_hops_to_base'] == 2
    assert doc['robots']['spot2']['max_hops_to_base'] == 0


def test_checkpoints_at_base_count_distinct_live_ids_last_writer_wins():
    stats = _stats()
    cp = TYPE_COMMS_CHECKPOINT
    stats.on_irm_nodes([('spot1/cp/1', cp, (10, 'spot1'), False),
                        ('spot1/cp/1', cp, (10, 'spot1'), False),   # again: still one
                        ('spot1/cp/2', cp, (11, 'spot1'), False),
                        ('spot1/bc/1', BREADCRUMB, (11, 'spot1'), False),
                        ('spot2/cp/1', cp, (12, 'spot2'), False)])
    stats.on_irm_nodes([('spot1/cp/2', cp, (20, 'spot1'), True),     # tombstoned
                        ('spot2/cp/1', cp, (5, 'spot2'), True)])     # older: loses
    assert stats.checkpoints_at_base('spot1') == 1
    assert stats.checkpoints_at_base('spot2') == 1
    assert stats.snapshot(0.0, {}, {})['robots']['spot1']['checkpoints_at_base'] == 1


def test_ticks_accumulate_distance_travel_and_time_with_a_route():
    stats = _stats()
    stats.on_tick(0.0, {'spot1': (0.0, 0.0)}, {'spot1': 0.0}, {'spot1': True})
    stats.on_tick(1.0, {'spot1': (30.0, 40.0)}, {'spot1': 50.0}, {'spot1': True})
    stats.on_tick(3.0, {'spot1': (10.0, 0.0)}, {'spot1': 90.0}, {'spot1': False})
    stats.on_tick(3.5, {'spot1': (10.0, 0.0)}, {'spot1': 90.0}, {'spot1': True})
    robot = stats.snapshot(3.5, {}, {})['robots']['spot1']
    assert robot['max_distance_from_base_m'] == pytest.approx(50.0)
    assert robot['travelled_m'] == pytest.approx(90.0)
    assert robot['time_with_route_to_base_s'] == pytest.approx(1.5)


def test_ncds_counters_and_unknown_robots():
    stats = _stats()
    stats.on_ncds('spot1', jams=2, skipped_for_teammate=1, backtracks=3)
    stats.on_ncds('spot1', jams=1, skipped_for_teammate=1, backtracks=3)  # never goes down
    stats.on_ncds('ghost', jams=9, skipped_for_teammate=9, backtracks=9)
    stats.on_behavior('ghost', STATE_RETURNING, 'x', 1)
    robot = stats.snapshot(0.0, {}, {})['robots']['spot1']
    assert (robot['jams'], robot['skipped_for_teammate'], robot['backtracks']) == (2, 1, 3)
    assert set(stats.snapshot(0.0, {}, {})['robots']) == {'spot1', 'spot2'}


def test_max_hops_come_from_the_datagrams_the_relay_delivered_to_the_base():
    relay = {'pairs': {'spot1->base': {'src': 'spot1', 'dst': 'base', 'max_hops': 3},
                       'base->spot2': {'src': 'base', 'dst': 'spot2', 'max_hops': 2},
                       'spot2->spot1': {'src': 'spot2', 'dst': 'spot1', 'max_hops': 4}}}
    assert max_hops_to_base(relay, ['spot1', 'spot2'], 'base') == {'spot1': 3, 'spot2': 0}
    assert max_hops_to_base({}, ['spot1'], 'base') == {'spot1': 0}


def test_only_the_dropping_robot_says_where_its_radio_fell():
    team = ['spot1', 'spot2']
    assert announcer_places('spot1/radio0', 'spot1', team, base='base')
    assert not announcer_places('spot1/radio0', 'spot2', team, base='base')  # from the IRM
    assert announcer_places('relay7', 'spot2', team, base='base')  # names no robot: first says
    assert announcer_places('other/radio1', 'spot2', team, base='base')


def test_a_radio_named_like_a_member_of_the_mesh_is_never_placed():
    team = ['spot1', 'spot2']
    assert not announcer_places('base', 'spot1', team, base='base')
    assert not announcer_places('spot2', 'spot1', team, base='base')
    assert not announcer_places('spot1', 'spot1', team, base='base')
