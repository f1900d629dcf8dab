"""
Link flapping: the link between two namespaces is cut and healed every few seconds while a
steady stream flows. Every message still arrives exactly once (key in order), and the memory
of both robots' data_reporter and mm_bridge processes (RSS sampled from /proc) stays bounded:
it grows by far less than the data that went through, so nothing keeps what was delivered.
"""

from __future__ import annotations

import threading
import time

import netlab
from test_system_exactly_once import settle

RATE_BIT_S = 20e6
LOSS = 0.05
DURATION_S = 30.0
UP_S, DOWN_S = 3.0, 1.5
TOPICS = {'telemetry': 'key', 'artifacts': 'mission-critical'}
KEY_HZ, KEY_BYTES = 40.0, 24576
MC_HZ, MC_BYTES = 5.0, 49152
KEY_COUNT, MC_COUNT = int(DURATION_S * KEY_HZ), int(DURATION_S * MC_HZ)
DEADLINE_S = 40.0
WARM_UP_S = 4.0
# A process that kept every message it carried would grow by about TOTAL_BYTES.
TOTAL_BYTES = KEY_COUNT * KEY_BYTES + MC_COUNT * MC_BYTES
# Measured: reporters settle 11-13 MiB above their warm-up RSS (Python and DDS pools), also
# over a 120 s run carrying 98 MB; bridges 1-7 MiB.
GROWTH_LIMIT = 20 * 1024 * 1024
# The base republishes with transient-local durability; keep-all (the mission-critical
# class's default) would make DDS keep every message ever delivered, which is growth by
# design, not a leak: the deployment bounds it, as here, with a history depth.
BASE_HISTORY = {'qos.history': 'keep_last', 'qos.depth': 200}


class RssSampler:
    """Samples the RSS of named processes twice a second in a thread."""

    def __init__(self, procs: dict) -> None:
        self.procs = procs
        self.samples: dict[str, list[tuple[float, int]]] = {name: [] for name in procs}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._start = time.monotonic()
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.5):
            for name, proc in self.procs.items():
                rss = proc.rss()
                if rss is not None:
                    self.samples[name].append((time.monotonic() - self._start, rss))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def growth(self, name: str) -> tuple[int, int, int]:
        """(RSS after warm-up, peak after it, growth) in bytes."""
        after = [rss for t, rss in self.samples[name] if t >= WARM_UP_S]
        return after[0], max(after), max(after) - after[0]


def test_flapping_link_delivers_everything_and_memory_stays_bounded(tmp_path):
    netlab.require_root()
    netlab.require_executables(('achord_data_reporter', 'data_reporter'),
                               ('achord_mm_bridge', 'mm_bridge'))
    key = tmp_path / 'key'
    key.write_text('6c' * 32)
    with netlab.NetLab() as lab:
        a, b = lab.add_host('spot1'), lab.add_host('base')
        link = lab.connect(a, b, rate_bit_s=RATE_BIT_S, loss=LOSS)
        common = dict(workdir=str(tmp_path), topics=TOPICS, key_file=str(key),
                      link_bytes_per_s=RATE_BIT_S / 8 * 0.975)
        base = netlab.start_robot(b, robot_id='base', peer_id='spot1', bind_addr=link.addr_b,
                                  peer_addr=link.addr_a, domain_id=67, sends=False,
                                  topic_extra=BASE_HISTORY, **common)
        spot = netlab.start_robot(a, robot_id='spot1', peer_id='base', bind_addr=link.addr_a,
                                  peer_addr=link.addr_b, domain_id=68, sends=True, **common)
        sink = netlab.Probe(b, {
            'namespace': '/base', 'diagnostics': True,
            'subscribe': [{'topic': 'spot1/telemetry', 'qos': 'key'},
                          {'topic': 'spot1/artifacts', 'qos': 'mission-critical'}]},
            netlab.ros_env(67))
        source = netlab.Probe(a, {
            'namespace': '/spot1', 'diagnostics': True,
            'publish': [{'topic': 'telemetry', 'qos': 'key', 'count': KEY_COUNT,
                         'rate_hz': KEY_HZ, 'size': KEY_BYTES},
                        {'topic': 'artifacts', 'qos': 'mission-critical', 'count': MC_COUNT,
                         'rate_hz': MC_HZ, 'size': MC_BYTES}]},
            netlab.ros_env(68))
        sampler = RssSampler({'spot1 reporter': spot[0], 'spot1 bridge': spot[1],
                              'base reporter': base[0], 'base bridge': base[1]})
        try:
            assert netlab.wait_until(lambda: len(sink.seqs('spot1/telemetry')) > 0, 30.0), (
                'the transfer never got going\n' + spot[0].log() + spot[1].log())
            flaps = 0
            end = time.monotonic() + DURATION_S
            while time.monotonic() < end - UP_S - DOWN_S:
                time.sleep(UP_S)
                link.cut()
                time.sleep(DOWN_S)
                link.heal()
                flaps += 1
            netlab.wait_until(lambda: len(set(sink.seqs('spot1/telemetry'))) >= KEY_COUNT
                              and len(set(sink.seqs('spot1/artifacts'))) >= MC_COUNT,
                              DEADLINE_S)
            # Only with nothing on the way is the count of duplicates final.
            pending = settle(source, sink, base[0])
            sampler.stop()
            key_problems = netlab.delivery_problems(KEY_COUNT, sink.rows('spot1/telemetry'),
                                                    ordered=True)
            mc_problems = netlab.delivery_problems(MC_COUNT, sink.rows('spot1/artifacts'),
                                                   ordered=False)
            logs = '\n'.join(f'--- {p.log_path}:\n{p.log()}' for p in (*spot, *base))
            print(f'{flaps} cuts; delivered key {len(sink.seqs("spot1/telemetry"))}, '
                  f'mission-critical {len(sink.seqs("spot1/artifacts"))}; '
                  f'{TOTAL_BYTES / 1e6:.1f} MB carried')
            for name in sampler.samples:
                first, peak, growth = sampler.growth(name)
                print(f'{name}: RSS {first / 2**20:.1f} MiB after warm-up, peak '
                      f'{peak / 2**20:.1f} MiB, growth {growth / 2**20:.1f} MiB')
            assert flaps >= 4
            assert TOTAL_BYTES > 1.5 * GROWTH_LIMIT, 'the run must carry more than it may grow'
            assert not pending, f'still on the way: {pending}\n{logs}'
            assert not key_problems and not mc_problems, f'{key_problems} {mc_problems}\n{logs}'
            for name in sampler.samples:
                growth = sampler.growth(name)[2]
                assert growth < GROWTH_LIMIT, (
                    f'{name} grew by {growth / 2**20:.1f} MiB while carrying '
                    f'{TOTAL_BYTES / 2**20:.1f} MiB (limit {GROWTH_LIMIT / 2**20:.0f} MiB)')
        finally:
            sampler.stop()
            source.close()
            sink.close()
