"""
The base's data_reporter is killed with SIGKILL mid-transfer and started again: its store
(SQLite) carries the received set and held key data over the crash, the sender resends what
was never acknowledged, and every message still reaches the base's subscriber exactly once,
key data in order. Two namespaces, the installed executables, a lossy rate-limited link.
The one repeat allowed is the reporter's documented window: a kill between a local publish
and the commit right after it republishes that tick's deliveries at restart, counted as
`redelivered_after_restart` (at least once locally, never lost).
"""

from __future__ import annotations

import time

import netlab
from test_system_exactly_once import complete, DEADLINE_S, judge, KEY_COUNT, RATE_BIT_S, \
    start_robots, wait_for_a_third

LOSS = 0.05


def test_receiver_killed_9_and_restarted_still_gets_everything_exactly_once(tmp_path):
    netlab.require_root()
    netlab.require_executables(('achord_data_reporter', 'data_reporter'),
                               ('achord_mm_bridge', 'mm_bridge'))
    with netlab.NetLab() as lab:
        a, b = lab.add_host('spot1'), lab.add_host('base')
        link = lab.connect(a, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
        spot, base, source, sink = start_robots(lab, link, tmp_path, domains=(65, 66))
        try:
            wait_for_a_third(sink, base[0].log)
            base[0].kill9()
            at_kill = len(sink.seqs('spot1/telemetry'))
            source.resume_publishing()  # the last third is published while the base is down
            time.sleep(1.0)
            restarted_ns = time.time_ns()
            base[0].start()
            print(f'base reporter killed with SIGKILL after {at_kill} key messages arrived')
            assert at_kill < KEY_COUNT, 'the kill came after the transfer'
            netlab.wait_until(lambda: complete(sink), DEADLINE_S)
            judge(spot, base, source, sink, restarted_ns=restarted_ns)
            assert base[0].starts == 2 and base[0].alive()
        finally:
            source.close()
            sink.close()
