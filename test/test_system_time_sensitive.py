"""
A time-sensitive topic crosses a lossy, rate-limited link through the real MM bridges beside
a saturated reliable stream (two namespaces, tbf 2 Mbit/s, 5 % nft drop each way).

Counts, not timings: no time-sensitive sample is sent twice (the sender's counters add up and
the receiver saw no replay), the samples arrive in increasing order, the reliable stream is
still complete exactly once and in order, and the time-sensitive share of the link stays
within its allocation (bytes sent <= allocation x elapsed + burst).
"""

from __future__ import annotations

import time

import netlab

RATE_BIT_S = 2e6
LOSS = 0.05
COUNT, SIZE, HZ = 300, 8192, 100.0  # 2.4 MB offered at 3 x the link: the link saturates
TS_HZ, TS_SIZE, TS_SECONDS = 50.0, 200, 15.0
TS_RATE = 20_000.0
TS_BURST = 4096.0
DEADLINE_S = 45.0


def _bridge_counters(probe: netlab.Probe) -> dict[str, int]:
    for name, values in dict(probe.diagnostics).items():
        if name.endswith('mm_bridge'):
            return {k: int(v) for k, v in values.items() if v.isdigit()}
    return {}


def test_time_sensitive_samples_cross_beside_a_saturated_reliable_stream(tmp_path):
    netlab.require_root()
    netlab.require_executables(('achord_mm_bridge', 'mm_bridge'),
                               ('achord_data_reporter', 'data_reporter'))
    key = tmp_path / 'key'
    key.write_text('5e' * 32)
    ts = {'topics.pose.data_class': 'time-sensitive',
          'topics.pose.type': 'std_msgs/msg/UInt8MultiArray',
          'topics.pose.rate_bytes_per_s': TS_RATE, 'topics.pose.burst_bytes': TS_BURST}
    with netlab.NetLab() as lab:
        a, b = lab.add_host('spot1'), lab.add_host('base')
        link = lab.connect(a, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
        common = dict(workdir=str(tmp_path), topics={'map': 'key'}, key_file=str(key),
                      link_bytes_per_s=RATE_BIT_S / 8 * 0.975)
        base = netlab.start_robot(b, robot_id='base', peer_id='spot1', bind_addr=link.addr_b,
                                  peer_addr=link.addr_a, domain_id=72, sends=False,
                                  topic_extra={'qos.depth': COUNT},
                                  bridge_extra={'topic_names': ['map', 'pose'], **ts}, **common)
        spot = netlab.start_robot(a, robot_id='spot1', peer_id='base', bind_addr=link.addr_a,
                                  peer_addr=link.addr_b, domain_id=71, sends=True,
                                  topic_extra={'codec': 'none'},
                                  bridge_extra={'topic_names': ['map', 'pose'], **ts,
                                                'topics.pose.destinations': ['base'],
                                                'topics.map.codec': 'none'}, **common)
        started = time.monotonic()
        sink = netlab.Probe(b, {'namespace': '/base', 'diagnostics': True, 'subscribe': [
            {'topic': 'spot1/map', 'qos': 'key'},
            {'topic': 'spot1/pose', 'qos': 'time-sensitive'}]}, netlab.ros_env(72))
        source = netlab.Probe(a, {'namespace': '/spot1', 'diagnostics': True, 'publish': [
            {'topic': 'pose', 'qos': 'time-sensitive', 'count': int(TS_HZ * TS_SECONDS),
             'rate_hz': TS_HZ, 'size': TS_SIZE},
            {'topic': 'map', 'qos': 'key', 'count': COUNT, 'rate_hz': HZ, 'size': SIZE,
             'depth': COUNT}]}, netlab.ros_env(71))
        try:
            def complete() -> bool:
                return len(set(sink.seqs('spot1/map'))) >= COUNT and len(source.done) == 2
            assert netlab.wait_until(complete, DEADLINE_S), (
                f'{len(set(sink.seqs("spot1/map")))} of {COUNT} reliable, done '
                f'{source.done}\n{spot[1].log()}\n{base[1].log()}')
            # Counters both bridges reported after the streams ended (late duplicates too).
            for probe in (source, sink):
                assert probe.await_reports('mm_bridge'), 'no fresh /diagnostics of a bridge'
            elapsed = time.monotonic() - started
            sent, received = _bridge_counters(source), _bridge_counters(sink)
            detail = f'sender {sent}\nreceiver {received}'
            # The reliable stream: complete, once, in order.
            problems = netlab.delivery_problems(COUNT, sink.rows('spot1/map'), ordered=True)
            assert not problems, f'{problems}\n{detail}'
            # Time-sensitive: every sample sent at most once, newest first.
            assert sent.get('ts_submitted', 0) >= 0.9 * TS_HZ * TS_SECONDS, detail
            assert sent['ts_submitted'] - sent.get('ts_superseded', 0) - sent.get(
                'ts_expired', 0) - sent['ts_sent'] in (0, 1), detail  # at most one waits
            assert received.get('drop_ts_replayed', 0) == 0, detail
            assert received.get('drop_ts_wrong_epoch', 0) == 0, detail
            seqs = sink.seqs('spot1/pose')
            assert seqs == sorted(set(seqs)), 'time-sensitive samples out of order'
            published = len(source.published.get('pose', []))
            assert len(seqs) >= 0.5 * published, f'{len(seqs)} of {published}\n{detail}'
            # The share: within the allocation (one datagram of debt at most).
            assert sent['ts_sent_bytes'] <= TS_RATE * elapsed + TS_BURST + 1500, detail
            print(f'time-sensitive {len(seqs)}/{published} delivered, sent '
                  f"{sent['ts_sent']} ({sent['ts_sent_bytes']} B in {elapsed:.1f} s, "
                  f"allocation {TS_RATE:.0f} B/s), superseded {sent.get('ts_superseded', 0)}"
                  f", expired {sent.get('ts_expired', 0)}; reliable {COUNT}/{COUNT}")
        finally:
            source.close()
            sink.close()
            for node in (*spot, *base):
                node.stop()
