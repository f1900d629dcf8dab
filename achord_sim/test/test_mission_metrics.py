"""Mission metrics computed from synthetic raw logs whose answers are known by construction."""

import math

from achord_sim import mission_metrics as mm

CLASSES = {'artifacts': 'mission-critical', 'telemetry': 'key'}


def _d(t, robot, topic, index, stamp, size=100, dup=False):
    return {'t': t, 'robot': robot, 'topic': topic, 'index': index, 'stamp': stamp,
            'bytes': size, 'dup': dup}


def _row(t, positions, hops, rx=0, tx=0):
    return {'t': t, 't_s': t - 100.0, 'base': [0.0, 0.0], 'positions': positions,
            'routes': {r: {'hops': h, 'snr_db': 10.0 if h else None} for r, h in hops.items()},
            'radios': {}, 'links': [], 'behaviors': {}, 'base_rx_bytes': rx,
            'base_tx_bytes': tx}


def test_delay_is_arrival_minus_publish_stamp_largest_per_class_duplicates_ignored():
    rows = [_d(10.0, 's1', 'telemetry', 0, 9.5), _d(12.0, 's1', 'telemetry', 1, 9.0),
            _d(30.0, 's1', 'telemetry', 1, 9.0, dup=True), _d(11.0, 's1', 'artifacts', 0, 10.8)]
    got = mm.max_delay_by_class(rows, CLASSES)
    assert math.isclose(got['mission-critical'], 0.2)
    assert got['key'] == 3.0


def test_outage_counts_a_gap_only_while_older_data_was_waiting():
    # 10 -> 30: a message stamped 9 arrives at 30, so data waited through the gap.
    # 30 -> 50: the message arriving at 50 was published at 49: it waited 1 s only.
    rows = [_d(10.0, 's1', 'telemetry', 0, 9.9), _d(30.0, 's1', 'telemetry', 1, 9.0),
            _d(50.0, 's1', 'telemetry', 2, 49.0)]
    assert mm.longest_outage_s(rows) == {'s1': 20.0}


def test_effective_range_uses_the_position_at_arrival_and_the_route_then():
    track = [_row(0.0, {'s1': [10.0, 0.0]}, {'s1': 1}), _row(1.0, {'s1': [20.0, 0.0]}, {'s1': 1}),
             _row(2.0, {'s1': [30.0, 0.0]}, {'s1': 2}), _row(3.0, {'s1': [40.0, 0.0]}, {'s1': 0})]
    rows = [_d(0.5, 's1', 'telemetry', 0, 0.4), _d(2.0, 's1', 'telemetry', 1, 1.9),
            _d(3.0, 's1', 'telemetry', 2, 1.0)]
    got = mm.effective_range_m(rows, track)
    assert math.isclose(got['direct_m'], 15.0)
    assert math.isclose(got['through_hops_m'], 30.0)
    assert got['unrouted_arrivals'] == 1  # at 3.0 the world had no route: not counted as range
    assert math.isclose(got['per_robot_m']['s1'], 40.0)


def test_up_time_and_reconnects_follow_the_route():
    hops = [1, 1, 0, 0, 2, 0, 1]
    track = [_row(float(t), {'s1': [0, 0]}, {'s1': h}) for t, h in enumerate(hops)]
    assert math.isclose(mm.up_time_fraction(track, ['s1'])['s1'], 4 / 7)
    assert mm.reconnects(track, 's1') == [4.0, 6.0]


def test_radio_rates_are_byte_differences_per_sample():
    track = [_row(0.0, {}, {}, rx=0, tx=0), _row(1.0, {}, {}, rx=250_000, tx=1000),
             _row(2.0, {}, {}, rx=375_000, tx=1000)]
    got = mm.radio_rates_mbit_s(track)
    assert math.isclose(got['peak_robots_to_base'], 2.0)
    assert math.isclose(got['mean_robots_to_base'], 1.5)
    assert math.isclose(got['peak_base_to_robots'], 0.008)


def test_messages_per_class_generated_delivered_lost_duplicated():
    traffic = {'s1': {'topics': {'telemetry': {'generated': 3}, 'artifacts': {'generated': 2}}}}
    rows = [_d(1, 's1', 'telemetry', 0, 0), _d(2, 's1', 'telemetry', 1, 0),
            _d(3, 's1', 'telemetry', 1, 0, dup=True), _d(4, 's1', 'artifacts', 0, 0)]
    got = mm.messages_by_class(rows, traffic, CLASSES)
    assert got['key'] == {'generated': 3, 'delivered': 2, 'lost': 1, 'duplicated': 1}
    assert got['mission-critical'] == {'generated': 2, 'delivered': 1, 'lost': 1,
                                       'duplicated': 0}


def test_time_exploring_per_robot_and_for_the_team():
    log = [{'t': 0.0, 'robot': 'a', 'kind': 'behavior', 'state': 'EXPLORING'},
           {'t': 5.0, 'robot': 'b', 'kind': 'behavior', 'state': 'EXPLORING'},
           {'t': 10.0, 'robot': 'a', 'kind': 'behavior', 'state': 'RETURNING'},
           {'t': 12.0, 'robot': 'b', 'kind': 'behavior', 'state': 'WAITING'},
           {'t': 20.0, 'robot': 'a', 'kind': 'behavior', 'state': 'EXPLORING'}]
    got = mm.exploring(log, end_t=25.0)
    assert got['per_robot_s'] == {'a': 15.0, 'b': 7.0}
    assert got['team_s'] == 17.0  # 0..12 and 20..25
    assert got['robots'] == ['a', 'b']


def test_backlog_after_reconnect_is_the_peak_in_the_window_after_each_return():
    track = [_row(float(t), {'s1': [0, 0]}, {'s1': h}) for t, h in enumerate([1, 0, 0, 1, 1])]
    log = [{'t': float(t), 'robot': 's1', 'kind': 'buffer', 'total_bytes': b, 'by_class': {}}
           for t, b in enumerate([0, 5000, 9000, 12000, 3000])]
    got = mm.backlog_after_reconnect(track, log, ['s1'], window_s=60.0)
    assert [(e['t'], e['peak_bytes']) for e in got['events']] == [(3.0, 12000)]
    assert got['events'][0]['curve'] == [(0.0, 12000), (1.0, 3000)]
    assert got['peak_bytes'] == 12000


def test_compute_builds_table_i_from_the_logs():
    track = [_row(100.0 + t, {'s1': [5.0 * t, 0.0]}, {'s1': 1}, rx=10_000 * t) for t in range(5)]
    logs = mm.RunLogs(
        deliveries=[_d(101.0, 's1', 'telemetry', 0, 100.5),
                    _d(103.0, 's1', 'artifacts', 0, 101.0)],
        track=track,
        robots_log=[{'t': 100.0, 'robot': 's1', 'kind': 'behavior', 'state': 'EXPLORING'}],
        traffic={'s1': {'topics': {'telemetry': {'generated': 1}, 'artifacts': {'generated': 1}}}},
        world={'radios': [{'id': 's1/radio0', 'by': 's1'}]})
    got = mm.compute(logs, ['s1'], CLASSES)
    t = got['table_i']
    assert (t['exploring_robots'], t['radios_deployed'], t['time_exploring_s']) == (1, 1, 4.0)
    assert t['max_delay_s'] == 2.0 and t['up_time_fraction'] == 1.0
    assert t['effective_range_m'] == 15.0
    assert t['peak_rate_robots_to_base_mbit_s'] == 0.08
    assert got['per_robot']['s1']['radios_deployed'] == 1
    assert got['mission_span_s'] == 4.0  # the world started at t = 100
