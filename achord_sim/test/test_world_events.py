"""World events: written as they happen, read back whole, replayed at their own times."""

import json
import random

from achord_sim import world_events
from achord_sim.motion import GoalMotion
from achord_sim.tunnel_world import world_from_dict
import pytest

WORLD = world_from_dict({
    'name': 'cross', 'base': [0.0, 1.0], 'tunnel_width_m': 4.0, 'start': 'portal',
    'nodes': {'portal': [0, 0], 'j': [40, 0], 'east': [120, 0], 'north': [40, 60],
              'south': [40, -50]},
    'edges': [['portal', 'j'], ['j', 'east'], ['j', 'north'], ['j', 'south']]})
PLACES = [(41.0, 30.0), (100.0, 0.0), (40.0, -45.0), (5.0, 0.0), (40.0, 59.0)]


def test_every_kind_reads_back_as_written(tmp_path):
    events = [world_events.goal(1.25, 'spot1', (41.0, 30.0)),
              world_events.radio(2.5, 'spot1/radio0', 'spot1', (40.0, 12.5)),
              world_events.radio_removed(9.0, 'spot1/radio0')]
    path = tmp_path / 'events.jsonl'
    path.write_text(''.join(json.dumps(e.row()) + '\n' for e in reversed(events)))
    assert world_events.load(path) == events  # in time order, whatever the file's order


def test_a_torn_last_line_is_skipped_but_a_bad_line_inside_is_an_error(tmp_path):
    path = tmp_path / 'events.jsonl'
    good = json.dumps(world_events.goal(1.0, 'spot1', (3.0, 0.0)).row())
    path.write_text(good + '\n{"t_s": 2.0, "ki')
    assert len(world_events.load(path)) == 1
    path.write_text('{"t_s": 2.0, "ki\n' + good + '\n')
    with pytest.raises(world_events.WorldEventsError, match='events.jsonl:1: not a JSON'):
        world_events.load(path)


@pytest.mark.parametrize('doc, message', [
    ({'t_s': 1.0, 'kind': 'teleport', 'robot': 'a'}, 'kind must be one of'),
    ({'t_s': -1.0, 'kind': 'goal', 'robot': 'a', 'x': 0, 'y': 0}, 't_s must be >= 0'),
    ({'t_s': 1.0, 'kind': 'goal', 'robot': 'a', 'x': float('nan'), 'y': 0}, "'x' must be"),
    ({'t_s': 1.0, 'kind': 'goal', 'robot': '', 'x': 0, 'y': 0}, "'robot' must be"),
    ({'t_s': 1.0, 'kind': 'radio', 'id': 'r', 'x': 0, 'y': 0}, "'by' must be"),
    ({'t_s': True, 'kind': 'radio_removed', 'id': 'r'}, "'t_s' must be a finite number"),
])
def test_a_malformed_event_names_the_line_and_the_field(tmp_path, doc, message):
    path = tmp_path / 'events.jsonl'
    path.write_text(json.dumps(doc) + '\n' + json.dumps(doc) + '\n')
    with pytest.raises(world_events.WorldEventsError, match=message) as caught:
        world_events.load(path)
    assert 'events.jsonl:1' in str(caught.value)


def test_a_missing_file_is_an_error():
    with pytest.raises(world_events.WorldEventsError, match='nowhere.jsonl'):
        world_events.load('/nonexistent/nowhere.jsonl')


def test_due_hands_each_event_out_once_in_time_order():
    replay = world_events.Replay([world_events.radio_removed(t, f'r{t}') for t in (3, 1, 2)])
    assert replay.due(0.5) == []
    assert [e.subject for e in replay.due(2.0)] == ['r1', 'r2']
    assert [e.subject for e in replay.due(10.0)] == ['r3'] and replay.remaining == 0
    assert replay.due(20.0) == []


@pytest.mark.parametrize('seed', range(20))
def test_goals_replayed_at_their_times_put_the_robot_where_it_was(seed):
    """
    Replayed goals give the live track.

    Live, goals and radio drops arrive between the world's updates (a drop steps the motion to
    where the robot is then); replayed, the world applies the recorded goals at its next
    update, each at its own time.
    """
    rng = random.Random(seed)
    tick = rng.choice([0.05, 0.2, 0.5])
    start_s = rng.uniform(0.0, 3.0)
    arrivals = sorted((rng.uniform(0.0, 60.0), rng.choice(('goal', 'drop')))
                      for _ in range(rng.randint(1, 12)))
    live = GoalMotion(WORLD, speed_m_s=2.0, start_s=start_s)
    recorded, live_track = [], []
    ticks = [k * tick for k in range(int(70 / tick))]
    for t in ticks:
        while arrivals and arrivals[0][0] <= t:
            at, kind = arrivals.pop(0)
            if kind == 'goal':
                place = rng.choice(PLACES)
                live.set_goal(place, at)
                recorded.append(world_events.goal(at, 'spot1', place))
            else:
                recorded.append(world_events.radio(at, f'r{at}', 'spot1', live.step(at)))
        live_track.append(live.step(t))
    rows = [json.loads(json.dumps(e.row())) for e in recorded]  # through the file format
    replay = world_events.Replay(world_events.parse(r, 'row') for r in rows)
    again, replayed_track = GoalMotion(WORLD, speed_m_s=2.0, start_s=start_s), []
    for t in ticks:
        for event in replay.due(t):
            if event.kind == 'goal':
                again.set_goal(event.position, event.t_s)
        replayed_track.append(again.step(t))
    assert len(replayed_track) == len(live_track)
    for a, b in zip(live_track, replayed_track):
        assert a == pytest.approx(b, abs=1e-4)
