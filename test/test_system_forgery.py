"""
Attacks without the team key against a running stream, in two network namespaces.

The three attacks of issue 12, in one run, against the installed executables (spot1 sends
key and mission-critical data to the base over a lossy rate-limited link, DDS stays in
each namespace; the bridges run without a key because the deployment allows it, the
reporters have the team key): (a) a local DDS participant on spot1 publishes forged Envelopes on
`achord/outbox` with a new epoch (epoch + 1 and 2^64-1), (b) one with the real epoch and
floor 10^9, and forged Acks covering 10^9 on `achord/ack_in`; (c) spoofed UDP datagrams,
made from the real ones sniffed off the link, which the keyless bridge cannot tell from real
ones. The stream continues, nothing is lost or delivered twice, no forged message is
delivered, every rejection is counted, and the attacked reporters' /diagnostics are at
ERROR while it happens.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading

from achord_common.testing import team_key
import netlab

RATE_BIT_S = 4e6
LOSS = 0.05
KEY_COUNT, KEY_BYTES, KEY_HZ = 90, 2048, 30.0
MC_COUNT, MC_BYTES, MC_HZ = 24, 8192, 8.0
DEADLINE_S = 40.0
TOPICS = {'telemetry': 'key', 'artifacts': 'mission-critical'}
DOMAINS = (112, 113)
ATTACKER = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'attacker.py')
BASE_REPORTER = '/base/data_reporter: data reporter'
SPOT_REPORTER = '/spot1/data_reporter: data reporter'
ERROR = 2


def _start(lab, tmp_path, *, before_source=None, **extra):
    """Start both robots, the sink, then (after before_source(link), if given) the source."""
    a, b = lab.add_host('spot1'), lab.add_host('base')
    link = lab.connect(a, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
    common = dict(workdir=str(tmp_path), topics=TOPICS, key_file=team_key(tmp_path),
                  link_bytes_per_s=RATE_BIT_S / 8 * 0.975, **extra)
    base = netlab.start_robot(b, robot_id='base', peer_id='spot1', bind_addr=link.addr_b,
                              peer_addr=link.addr_a, domain_id=DOMAINS[1], sends=False,
                              topic_extra={'qos.depth': 1000}, **common)
    spot = netlab.start_robot(a, robot_id='spot1', peer_id='base', bind_addr=link.addr_a,
                              peer_addr=link.addr_b, domain_id=DOMAINS[0], sends=True,
                              **common)
    sink = netlab.Probe(b, {
        'namespace': '/base', 'diagnostics': True,
        'subscribe': [{'topic': 'spot1/telemetry', 'qos': 'key'},
                      {'topic': 'spot1/artifacts', 'qos': 'mission-critical'}]},
        netlab.ros_env(DOMAINS[1]))
    if before_source is not None:
        before_source(link)
    source = netlab.Probe(a, {
        'namespace': '/spot1', 'diagnostics': True,
        'publish': [{'topic': 'telemetry', 'qos': 'key', 'count': KEY_COUNT,
                     'rate_hz': KEY_HZ, 'size': KEY_BYTES},
                    {'topic': 'artifacts', 'qos': 'mission-critical', 'count': MC_COUNT,
                     'rate_hz': MC_HZ, 'size': MC_BYTES}]},
        netlab.ros_env(DOMAINS[0]))
    return link, spot, base, source, sink


class _Attacker:
    """One attacker process (attacker.py) and the lines it printed, read as they come."""

    def __init__(self, host, mode: str, spec: dict, domain: int) -> None:
        self.proc = host.popen([sys.executable, ATTACKER, mode, json.dumps(spec)],
                               env=netlab.ros_env(domain), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)

    def ready(self, timeout_s: float) -> bool:
        """Wait until it says READY (listening, matched), or it died, or the timeout."""
        def said() -> bool:
            return any(line.startswith('READY') for line in self.lines)
        netlab.wait_until(lambda: said() or self.proc.poll() is not None, timeout_s)
        return said()

    def stop(self) -> str:
        """Stop it (SIGINT, then SIGKILL) and return all it printed."""
        if self.proc.poll() is None:
            self.proc.send_signal(2)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._reader.join(timeout=5)
        return ''.join(self.lines)


def _counter(probe, name: str, key: str) -> int:
    return int(float(probe.diagnostics.get(name, {}).get(key, '0')))


def _complete(sink) -> bool:
    return (len(set(sink.seqs('spot1/telemetry'))) >= KEY_COUNT
            and len(set(sink.seqs('spot1/artifacts'))) >= MC_COUNT)


def _judge(spot, base, source, sink, attack_log: str) -> None:
    # The counters checked below as 0 are of reports made after this point; anything
    # delivered twice shows up meanwhile.
    assert sink.await_reports(BASE_REPORTER), 'the base reporter sent no fresh /diagnostics'
    problems = {
        'key': netlab.delivery_problems(KEY_COUNT, sink.rows('spot1/telemetry'), ordered=True),
        'mission-critical': netlab.delivery_problems(MC_COUNT, sink.rows('spot1/artifacts'),
                                                     ordered=False)}
    detail = '\n'.join(f'--- {name}:\n{proc.log()}' for name, proc in (
        ('spot1 reporter', spot[0]), ('spot1 bridge', spot[1]), ('base reporter', base[0]),
        ('base bridge', base[1])))
    detail += f'\n--- attacker:\n{attack_log}\n--- base: {sink.diagnostics.get(BASE_REPORTER)}'
    print(f"delivered key {len(sink.seqs('spot1/telemetry'))}/{KEY_COUNT}, mission-critical "
          f"{len(sink.seqs('spot1/artifacts'))}/{MC_COUNT}")
    assert source.done == {'telemetry': KEY_COUNT, 'artifacts': MC_COUNT}, detail
    # 0 lost, 0 twice, key in order, and 0 bogus: a forged payload (seq 777777) is unexpected.
    assert not problems['key'] and not problems['mission-critical'], f'{problems}\n{detail}'
    for name in ('source_epochs', 'floor_advances', 'stale_epoch', 'inconsistent_floor'):
        assert _counter(sink, BASE_REPORTER, name) == 0, (name, detail)


def test_forged_envelopes_acks_and_spoofed_datagrams_change_nothing(tmp_path):
    """
    One run, both attackers at once, so the counts add up exactly.

    The bridges run without a key (allow_unauthenticated); the reporters have the team key.
    The DDS intruder's Envelopes carry no tag (new epoch, 2^64-1) or a random one (floor
    10^9); the spoofer's carry a random tag, so envelopes_bad_auth = copies + what of the
    spoofed datagrams the link and the keyless bridge let through.
    """
    netlab.require_root()
    netlab.require_executables(('achord_data_reporter', 'data_reporter'),
                               ('achord_mm_bridge', 'mm_bridge'))
    copies, count = 3, 6
    attackers: dict[str, _Attacker] = {}

    def start_attackers(link) -> None:
        # Before the stream starts: a short stream is over before a late attacker (rclpy
        # takes seconds to start on a loaded machine) has seen the Envelopes it waits for.
        attackers['intruder'] = _Attacker(link.a, 'envelopes', {
            'namespace': '/spot1', 'topic': 'telemetry', 'after': 20, 'copies': copies},
            DOMAINS[0])
        attackers['spoofer'] = _Attacker(link.a, 'datagrams', {
            'dev': link.dev_a, 'robot': 'spot1', 'destination': 'base',
            'target': link.addr_b, 'port': 47500, 'topic': 'telemetry', 'after': 120,
            'count': count}, DOMAINS[0])
        for name, attacker in attackers.items():
            assert attacker.ready(30.0), f'the {name} never got ready:\n{attacker.stop()}'

    with netlab.NetLab() as lab:
        keyless = {'key_file': '', 'allow_unauthenticated': True}
        try:
            link, spot, base, source, sink = _start(lab, tmp_path, bridge_extra=keyless,
                                                    before_source=start_attackers)
        except BaseException:
            for attacker in attackers.values():
                attacker.stop()
            raise
        intruder, spoofer = attackers['intruder'], attackers['spoofer']
        try:
            assert netlab.wait_until(lambda: _complete(sink), DEADLINE_S), (
                'the stream did not complete\n' + spot[0].log() + base[0].log())
            assert netlab.wait_until(lambda: spoofer.proc.poll() is not None, 10.0)
            spoofed = spoofer.stop()
            assert f'SPOOFED {count}' in spoofed, spoofed

            def rejected(name):
                return _counter(sink, BASE_REPORTER, name)
            # (a) no tag: a new epoch, and 2^64-1; (b) floor 10^9 with a wrong tag, plus
            # (c) what crossed the keyless bridge; forged Acks at spot1.
            assert netlab.wait_until(lambda: (
                rejected('envelopes_unauthenticated') == 2 * copies
                and rejected('envelopes_bad_auth') > copies
                and _counter(source, SPOT_REPORTER, 'acks_bad_auth') == copies), 20.0), (
                json.dumps({'base reporter': sink.diagnostics.get(BASE_REPORTER),
                            'spot1 reporter': source.diagnostics.get(SPOT_REPORTER),
                            'spoofer': spoofed, 'intruder': intruder.stop(),
                            'spot1 bridge': source.diagnostics.get('/spot1/mm_bridge'),
                            'base bridge': sink.diagnostics.get('/base/mm_bridge')}, indent=1))
            got_in = rejected('envelopes_bad_auth') - copies
            assert netlab.wait_until(lambda: '/base/mm_bridge' in sink.diagnostics, 10.0)
            print({k: v for k, v in sink.diagnostics['/base/mm_bridge'].items()
                   if k.startswith(('drop_', 'received', 'messages'))})
            print(f'{got_in} of {count} spoofed Envelopes crossed the keyless bridge; the '
                  f"reporter refused each one, and {rejected('envelopes_unauthenticated')} "
                  f'+ {copies} forged on the outbox, {copies} forged Acks at spot1')
            assert 1 <= got_in <= count
            assert ERROR in sink.level_history[BASE_REPORTER], 'the attacked base stayed OK'
            assert ERROR in source.level_history[SPOT_REPORTER], 'forged Acks left spot1 OK'
            assert _counter(source, SPOT_REPORTER, 'acks_beyond_sent') == 0
            assert sink.diagnostics['/base/mm_bridge']['authenticated'] == 'false'
            logs = intruder.stop() + spoofed
            assert 'FORGED' in logs, logs
            _judge(spot, base, source, sink, logs)
        finally:
            intruder.stop()
            spoofer.stop()
            source.close()
            sink.close()
