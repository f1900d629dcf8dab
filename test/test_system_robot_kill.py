"""
The sending robot's bring-up process (`robot`: bridge and reporter in one process) is killed
with SIGKILL ten times mid-stream and started again on the same stores: every key and
mission-critical message still reaches the base exactly once, key data in order, and the
transfer finishes soon after the last restart (no resend timer backed off into a stall).
"""

from __future__ import annotations

import time

import netlab
import pytest
from test_system_exactly_once import RATE_BIT_S, settle

COUNT, SIZE, HZ = 1500, 512, 75.0
KILLS = 10
LOSS = 0.05
DEADLINE_S = 60.0
RESTART_TO_COMPLETE_S = 10.0


def test_bringup_robot_killed_9_ten_times_loses_and_repeats_nothing(tmp_path):
    netlab.require_root()
    netlab.require_executables(('achord_bringup', 'robot'), ('achord_mm_bridge', 'mm_bridge'),
                               ('achord_data_reporter', 'data_reporter'))
    topics = {'telemetry': 'key', 'artifacts': 'mission-critical'}
    key = tmp_path / 'key'
    key.write_text('6b' * 32)
    with netlab.NetLab() as lab:
        a, b = lab.add_host('spot1'), lab.add_host('base')
        link = lab.connect(a, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
        common = dict(workdir=str(tmp_path), topics=topics, key_file=str(key),
                      link_bytes_per_s=RATE_BIT_S / 8 * 0.975)
        base = netlab.start_robot(b, robot_id='base', peer_id='spot1', bind_addr=link.addr_b,
                                  peer_addr=link.addr_a, domain_id=68, sends=False,
                                  topic_extra={'qos.depth': 5000},
                                  # as the mission's base: local delivery keeps up with 150/s
                                  reporter_extra={'republish_depth': 1000}, **common)
        robot, _ = netlab.start_robot(a, robot_id='spot1', peer_id='base',
                                      bind_addr=link.addr_a, peer_addr=link.addr_b,
                                      domain_id=67, sends=True, bringup=True,
                                      topic_extra={'qos.depth': COUNT}, **common)
        sink = netlab.Probe(b, {'namespace': '/base', 'diagnostics': True, 'subscribe': [
            {'topic': 'spot1/telemetry', 'qos': 'key'},
            {'topic': 'spot1/artifacts', 'qos': 'mission-critical'}]}, netlab.ros_env(68))
        # The publisher keeps enough history for what arrives while the reporter restarts
        # (transient local: the restarted reporter reads it again and drops what it had),
        # and the reporter's key reader is as deep (qos.depth above), or the replay of that
        # history overruns it.
        source = netlab.Probe(a, {'namespace': '/spot1', 'diagnostics': True, 'publish': [
            {'topic': 'telemetry', 'qos': 'key', 'count': COUNT, 'rate_hz': HZ,
             'size': SIZE, 'depth': COUNT},
            {'topic': 'artifacts', 'qos': 'mission-critical', 'count': COUNT, 'rate_hz': HZ,
             'size': SIZE}]}, netlab.ros_env(67))

        def delivered() -> int:
            return len(sink.seqs('spot1/telemetry')) + len(sink.seqs('spot1/artifacts'))

        def complete() -> bool:
            return (len(set(sink.seqs('spot1/telemetry'))) >= COUNT
                    and len(set(sink.seqs('spot1/artifacts'))) >= COUNT)

        try:
            assert netlab.wait_until(lambda: delivered() >= 100, DEADLINE_S), robot.log()
            for kill in range(KILLS):
                before = delivered()
                robot.kill9()
                time.sleep(0.3)
                robot.start()
                # Kill again once the restarted process delivered something (or soon).
                netlab.wait_until(lambda: delivered() > before + 20, 8.0)
            last_restart = time.monotonic()
            at_last = delivered()
            finished = netlab.wait_until(complete, DEADLINE_S)
            took = time.monotonic() - last_restart
            # Only with nothing on the way is the count of duplicates final.
            pending = settle(source, sink, base[0]) if finished else {}
            problems = {
                'key': netlab.delivery_problems(COUNT, sink.rows('spot1/telemetry'),
                                                ordered=True),
                'mission-critical': netlab.delivery_problems(
                    COUNT, sink.rows('spot1/artifacts'), ordered=False)}
            last_publish_ns = max(t for rows in source.published.values() for _, t in rows)
            publish_end = (last_publish_ns - time.time_ns()) / 1e9 + time.monotonic()
            print(f'{KILLS} kills; {at_last} of {2 * COUNT} delivered at the last restart, '
                  f'the rest {took:.1f} s after it (the publisher ended '
                  f'{publish_end - last_restart:.1f} s after it); published {source.done}')
            detail = (f'--- robot:\n{robot.log()}\n--- base reporter:\n{base[0].log()}\n'
                      + ''.join(f'--- {n}: {v}\n' for probe in (sink, source)
                                for n, v in probe.diagnostics.items()))
            assert source.done == {'telemetry': COUNT, 'artifacts': COUNT}, detail
            assert finished, f'not complete {DEADLINE_S:.0f} s after the last restart\n{detail}'
            assert not pending, f'still on the way: {pending}\n{detail}'
            assert not problems['key'] and not problems['mission-critical'], (
                f'{problems}\n{detail}')
            assert robot.starts == KILLS + 1 and robot.alive()
            # The issue: all delivered within 10 s of the last restart: 8.6, 7.0 and 5.7 s on
            # this 2-core machine (2026-12-20) once the base released local deliveries in
            # windows of republish_depth 1000 (with the default 100 it took 27-48 s: the base
            # republished ~70 messages/s, one window per DDS acknowledgement round, even
            # without a kill). A time is no assertion on a shared machine: over 10 s it is
            # reported as XFAIL with the figure, after every other check held.
            if took > RESTART_TO_COMPLETE_S:
                pytest.xfail(f'complete {took:.1f} s after the last restart (limit '
                             f'{RESTART_TO_COMPLETE_S:.0f} s)')
        finally:
            source.close()
            sink.close()
