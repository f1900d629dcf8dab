"""
A full disk under the real data_reporter: its store directory is a 2 MB tmpfs. Commits fail
once it is full; unsaved data stays within max_unsaved_bytes (bounded RSS), what does not fit
is refused and counted, /diagnostics says ERROR; once space is freed the commits succeed,
the ERROR clears, new data is accepted and every published message is either queued or
counted as refused.
"""

from __future__ import annotations

import os
import subprocess

from achord_common.testing import team_key
import netlab

PUBLISHED = 1500
SIZE = 20_000  # random bytes: 30 MB in all, fifteen times the disk
UNSAVED_BOUND = 262_144
AFTER = 20
NAME = '/spot1/data_reporter: data reporter'


def _values(probe: netlab.Probe) -> dict[str, str]:
    return probe.diagnostics.get(NAME, {})


def _count(probe: netlab.Probe, key: str) -> int:
    return int(float(_values(probe).get(key, '0')))


def _probe(lab_host, env, count: int, name: str) -> netlab.Probe:
    return netlab.Probe(lab_host, {
        'name': name, 'namespace': '/spot1', 'diagnostics': True,
        'publish': [{'topic': 'data', 'qos': 'mission-critical', 'count': count,
                     'rate_hz': 400, 'size': SIZE}]}, env)


def test_full_store_directory_bounds_memory_says_error_and_recovers(tmp_path):
    netlab.require_root()
    exe = netlab.require_executables(('achord_data_reporter', 'data_reporter'))['data_reporter']
    store = tmp_path / 'store'
    store.mkdir()
    subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(store)], check=True)
    reporter = probe = after = None
    try:
        with open(store / 'filler', 'wb') as filler:  # what the test frees later
            filler.write(os.urandom(1_300_000))
        params = netlab.write_params(str(tmp_path / 'p.yaml'), {
            'robot_id': 'spot1', 'store_dir': str(store), 'status_period_s': 0.25,
            'key_file': team_key(tmp_path),
            'max_unsaved_bytes': UNSAVED_BOUND, 'diagnostics.quiet_s': 2.0,
            'diagnostics.stranded_after_s': 3600.0, 'topic_names': ['data'],
            'topics.data.type': 'std_msgs/msg/UInt8MultiArray',
            'topics.data.data_class': 'mission-critical', 'topics.data.destinations': ['base'],
            'topics.data.codec': 'none'})
        with netlab.NetLab() as lab:
            host = lab.add_host('spot1')
            env = netlab.ros_env(71)
            reporter = netlab.NodeProcess(host, [exe, '--ros-args', '--params-file', params,
                                                 '-r', '__ns:=/spot1'],
                                          env, str(tmp_path / 'reporter.log')).start()
            probe = _probe(host, env, PUBLISHED, 'filler_probe')
            assert netlab.wait_until(lambda: _values(probe), 20), reporter.log()
            rss_start = reporter.rss()
            rss_peak = rss_start
            while probe.done.get('data') is None and reporter.alive():
                rss_peak = max(rss_peak, reporter.rss() or 0)
                netlab.wait_until(lambda: probe.done.get('data') is not None, 0.2)
            assert probe.done.get('data') == PUBLISHED, probe.other[-5:]

            def all_counted() -> bool:
                return (_count(probe, 'local_messages') + _count(probe, 'refused_unsaved_local')
                        == PUBLISHED)
            assert netlab.wait_until(all_counted, 20), (_values(probe), reporter.log())
            rss_peak = max(rss_peak, reporter.rss() or 0)
            level, message = probe.levels[NAME]
            accepted = _count(probe, 'local_messages')
            refused = _count(probe, 'refused_unsaved_local')
            print(f'full disk: {accepted} accepted, {refused} refused, unsaved '
                  f"{_values(probe)['unsaved_bytes']} bytes, RSS {rss_start / 1e6:.1f} -> "
                  f'{rss_peak / 1e6:.1f} MB; level {level}: {message}')
            assert level == 2 and 'store commits fail' in message
            assert refused > PUBLISHED // 2 and _count(probe, 'store_errors') > 0
            assert int(_values(probe)['unsaved_bytes']) <= UNSAVED_BOUND
            # Unbounded, the 30 MB published would stay in memory; bounded, a few MB move.
            assert rss_peak - rss_start < 12_000_000, (rss_start, rss_peak)

            os.remove(store / 'filler')  # space comes back

            def recovered() -> bool:
                status = probe.levels.get(NAME, (2, ''))
                return status[0] < 2 and int(_values(probe).get('unsaved_bytes', 1)) == 0
            assert netlab.wait_until(recovered, 20), (probe.levels[NAME], reporter.log())
            after = _probe(host, env, AFTER, 'after_probe')

            def after_committed() -> bool:
                # Counted and committed: a report taken between a message's arrival and the
                # next commit shows it unsaved (seen on a loaded machine).
                return (_count(after, 'local_messages') == accepted + AFTER
                        and int(_values(after).get('unsaved_bytes', 1)) == 0)
            assert netlab.wait_until(after_committed, 20), (_values(after), reporter.log())
            values = _values(after)
            assert _count(after, 'refused_unsaved_local') == refused  # nothing refused now
            assert int(values['queued_messages']) == accepted + AFTER  # all queued, none lost
            assert int(values['unsaved_bytes']) == 0 and after.levels[NAME][0] < 2
            assert 'store commits fail' not in after.levels[NAME][1]
            assert reporter.alive()
    finally:
        for proc in (probe, after):
            if proc is not None:
                proc.close()
        if reporter is not None:
            reporter.stop()
        subprocess.run(['umount', '-l', str(store)], check=False)
