"""
Three hosts in a chain, spot1 - relay - base: the middle host forwards IP between its two
links (no ACHORD node runs there), each hop is rate-limited and lossy, and the far hop is cut
mid-transfer. Key data arrives in order and everything exactly once.
"""

from __future__ import annotations

import netlab
from test_system_exactly_once import cut_mid_transfer, judge, RATE_BIT_S, start_robots

HOP_LOSS = 0.05


def _subnet(addr: str) -> str:
    return addr.rsplit('.', 1)[0] + '.0/24'


def test_exactly_once_through_a_forwarding_middle_host(tmp_path):
    netlab.require_root()
    netlab.require_executables(('achord_data_reporter', 'data_reporter'),
                               ('achord_mm_bridge', 'mm_bridge'))
    with netlab.NetLab() as lab:
        spot, relay, base = lab.add_host('spot1'), lab.add_host('relay'), lab.add_host('base')
        near = lab.connect(spot, relay, rate_bit_s=RATE_BIT_S, loss=HOP_LOSS)
        far = lab.connect(relay, base, rate_bit_s=RATE_BIT_S, loss=HOP_LOSS)
        relay.enable_forwarding()
        spot.add_route(_subnet(far.addr_b), near.addr_b)
        base.add_route(_subnet(near.addr_a), far.addr_a)
        spot_stack, base_stack, source, sink = start_robots(
            lab, near, tmp_path, base_host=base, base_addr=far.addr_b, spot_addr=near.addr_a,
            domains=(63, 64))
        try:
            cut_mid_transfer(source, sink, far, lambda: spot_stack[1].log() + base_stack[1].log(),
                             'far hop cut')
            judge(spot_stack, base_stack, source, sink)
            forwarded = sum(netlab.dev_bytes(relay, dev)[1] for dev in (near.dev_b, far.dev_a))
            print(f'the relay forwarded {forwarded} bytes')
        finally:
            source.close()
            sink.close()
