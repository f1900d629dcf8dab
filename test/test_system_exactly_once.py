"""
Two robots in two network namespaces: key data in order and mission-critical data, each
exactly once, across 10 % loss and a cut mid-transfer.

Each namespace runs the installed `data_reporter` and `mm_bridge` executables and a probe
(test/netlab.py) that plays the local publisher (spot1) or subscriber (base). DDS stays on
each namespace's loopback, so the only way across is the bridges' UDP over the emulated link:
tbf on each sender's egress, nft random drop on each receiver's ingress (DESIGN.md section 6).
"""

from __future__ import annotations

import time

import netlab

RATE_BIT_S = 4e6
LOSS = 0.10
KEY_COUNT, KEY_BYTES, KEY_HZ = 150, 2048, 30.0
MC_COUNT, MC_BYTES, MC_HZ = 60, 8192, 12.0
CUT_S = 3.0
DEADLINE_S = 40.0
TOPICS = {'telemetry': 'key', 'artifacts': 'mission-critical'}
# The source publishes two thirds, then waits for the test's go (Probe.resume_publishing):
# what the test does "mid-transfer" then always meets a transfer with a third still to come.
HOLD_KEY_AT, HOLD_MC_AT = KEY_COUNT * 2 // 3, MC_COUNT * 2 // 3


def start_robots(lab, link, tmp_path, *, base_host=None, base_addr=None, spot_addr=None,
                 domains=(61, 62), **extra):
    """spot1 (sending) on link.a, base (receiving) on link.b; both stacks and both probes."""
    key = tmp_path / 'key'
    key.write_text('6b' * 32)
    base_host = base_host or link.b
    base_addr = base_addr or link.addr_b
    spot_addr = spot_addr or link.addr_a
    common = dict(workdir=str(tmp_path), topics=TOPICS, key_file=str(key),
                  link_bytes_per_s=RATE_BIT_S / 8 * 0.975, **extra)
    base = netlab.start_robot(base_host, robot_id='base', peer_id='spot1', bind_addr=base_addr,
                              peer_addr=spot_addr, domain_id=domains[1], sends=False,
                              topic_extra={'qos.depth': 1000}, **common)
    spot = netlab.start_robot(link.a, robot_id='spot1', peer_id='base', bind_addr=spot_addr,
                              peer_addr=base_addr, domain_id=domains[0], sends=True, **common)
    sink = netlab.Probe(base_host, {
        'namespace': '/base', 'diagnostics': True,
        'subscribe': [{'topic': 'spot1/telemetry', 'qos': 'key'},
                      {'topic': 'spot1/artifacts', 'qos': 'mission-critical'}]},
        netlab.ros_env(domains[1]))
    source = netlab.Probe(link.a, {
        'namespace': '/spot1', 'diagnostics': True,
        'publish': [{'topic': 'telemetry', 'qos': 'key', 'count': KEY_COUNT,
                     'rate_hz': KEY_HZ, 'size': KEY_BYTES, 'hold_at': HOLD_KEY_AT},
                    {'topic': 'artifacts', 'qos': 'mission-critical', 'count': MC_COUNT,
                     'rate_hz': MC_HZ, 'size': MC_BYTES, 'hold_at': HOLD_MC_AT}]},
        netlab.ros_env(domains[0]))
    return spot, base, source, sink


def wait_for_a_third(sink, logs) -> None:
    """
    Wait until a third of the key data arrived, so what follows hits a running transfer.

    The source holds at two thirds until the caller's `source.resume_publishing()`.
    """
    assert netlab.wait_until(
        lambda: len(sink.seqs('spot1/telemetry')) >= KEY_COUNT // 3, DEADLINE_S), (
        'the transfer never got going\n' + logs())


def cut_mid_transfer(source, sink, hop, logs, what: str = 'cut') -> None:
    """
    Cut `hop` for CUT_S once a third of the key data arrived, heal it, then wait for all.

    The last third is published during the cut, so it must wait in the sender's store.
    """
    wait_for_a_third(sink, logs)
    hop.cut()
    source.resume_publishing()
    time.sleep(CUT_S)
    at_heal = len(sink.seqs('spot1/telemetry'))
    hop.heal()
    print(f'{what} for {CUT_S} s after {at_heal} key messages had arrived')
    assert at_heal < KEY_COUNT, 'the cut came after the transfer'
    netlab.wait_until(lambda: complete(sink), DEADLINE_S)


def complete(sink) -> bool:
    return (len(set(sink.seqs('spot1/telemetry'))) >= KEY_COUNT
            and len(set(sink.seqs('spot1/artifacts'))) >= MC_COUNT)


def settle(source, sink, base_reporter=None) -> dict[str, dict]:
    """
    Wait until nothing is on the way that could still reach the sink; return what still was.

    First spot1's reporter and bridge (its queues empty: every message acknowledged end to
    end, so none is sent again; no datagram unacknowledged hop by hop), then the base's
    (nothing held, waiting or unacknowledged by the sink; no datagram unacknowledged). With
    `base_reporter` (a process that never restarted): until the sink printed as many
    messages as that reporter published.
    """
    pending = source.await_settled('data reporter', 'mm_bridge')
    pending.update(sink.await_settled('data reporter', 'mm_bridge'))
    if base_reporter is not None and not pending:
        def published() -> int:
            name = next(n for n in sink.diagnostics if n.endswith('data reporter'))
            return int(sink.diagnostics[name].get('delivered', '0'))
        if not netlab.wait_until(lambda: len(sink.rows('spot1/telemetry')) + len(
                sink.rows('spot1/artifacts')) == published(), DEADLINE_S):
            pending['sink'] = {'printed': len(sink.rows('spot1/telemetry')) + len(
                sink.rows('spot1/artifacts')), 'base reporter delivered': published()}
    return pending


def _restart_repeats(rows, restarted_ns: int) -> tuple[list, int]:
    """
    Take out the second copy of each message first received before `restarted_ns`.

    Return the rows left and how many were taken out: the copies a base reporter killed
    between a publish and the commit after it republishes at restart.
    """
    first: dict[int, int] = {}
    repeated: set[int] = set()  # one repeat each, no more
    kept = []
    for row in rows:
        seq, recv_ns = row[0], row[2]
        if seq in first and seq not in repeated and first[seq] < restarted_ns <= recv_ns:
            repeated.add(seq)
            continue
        first.setdefault(seq, recv_ns)
        kept.append(row)
    return kept, len(repeated)


def judge(spot, base, source, sink, *, restarted_ns: int | None = None) -> None:
    """
    Every message exactly once and intact, key in order; the logs if not.

    With `restarted_ns` (when the killed base reporter was started again): a message the sink
    had before it may arrive once more, as many as the restarted reporter counts in
    `redelivered_after_restart`. That is the reporter's documented window (its README,
    "Receiver"): the local publish cannot be part of a commit, so a SIGKILL between a publish
    and the commit right after it republishes that tick's deliveries: at least once
    locally, never lost. Anything else twice is a failure.
    """
    # Only then is a duplicate count final: a late copy would come from something on the way.
    pending = settle(source, sink, base[0] if base[0].starts == 1 else None)
    rows = {'key': sink.rows('spot1/telemetry'), 'mission-critical': sink.rows('spot1/artifacts')}
    repeats = 0
    if restarted_ns is not None:
        for cls in rows:
            rows[cls], n = _restart_repeats(rows[cls], restarted_ns)
            repeats += n
    problems = {
        'key': netlab.delivery_problems(KEY_COUNT, rows['key'], ordered=True),
        'mission-critical': netlab.delivery_problems(MC_COUNT, rows['mission-critical'],
                                                     ordered=False)}
    if repeats:
        counted = sum(int(values.get('redelivered_after_restart', '0'))
                      for name, values in sink.diagnostics.items() if 'data reporter' in name)
        print(f'{repeats} republished at restart, counted redelivered_after_restart {counted}')
        if repeats > counted:
            problems['restart'] = [f'{repeats} repeated at restart, only {counted} counted']
    detail = '\n'.join(f'--- {name}:\n{proc.log()}' for name, proc in (
        ('spot1 reporter', spot[0]), ('spot1 bridge', spot[1]), ('base reporter', base[0]),
        ('base bridge', base[1])))
    detail += f'\n--- probes: {source.other[-10:]} {sink.other[-10:]} published {source.done}'
    detail += ''.join(f'\n--- {name}: {values}' for name, values in sink.diagnostics.items()
                      if 'data reporter' in name)
    print(f"delivered key {len(sink.seqs('spot1/telemetry'))}/{KEY_COUNT}, mission-critical "
          f"{len(sink.seqs('spot1/artifacts'))}/{MC_COUNT}")
    assert source.done == {'telemetry': KEY_COUNT, 'artifacts': MC_COUNT}, detail
    assert not pending, f'still on the way: {pending}\n{detail}'
    assert not any(problems.values()), f'{problems}\n{detail}'


def test_exactly_once_in_order_across_loss_and_a_cut(tmp_path):
    netlab.require_root()
    netlab.require_executables(('achord_data_reporter', 'data_reporter'),
                               ('achord_mm_bridge', 'mm_bridge'))
    with netlab.NetLab() as lab:
        a, b = lab.add_host('spot1'), lab.add_host('base')
        link = lab.connect(a, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
        spot, base, source, sink = start_robots(lab, link, tmp_path)
        try:
            cut_mid_transfer(source, sink, link, lambda: spot[0].log() + spot[1].log())
            judge(spot, base, source, sink)
        finally:
            source.close()
            sink.close()
