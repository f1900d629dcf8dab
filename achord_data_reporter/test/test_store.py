"""The SQLite store: batched commits survive kill -9, corrupt files are moved aside."""

import os
import sqlite3
import subprocess
import sys
import textwrap

from achord_data_reporter.store import Store, StoreError
import pytest


def test_committed_state_round_trips(tmp_path):
    path = str(tmp_path / 'r.sqlite3')
    s = Store(path)
    s.stage_enqueue(('base', 'map', 1, 1, 10, 5.0, b'abc'))
    s.stage_enqueue(('base', 'map', 2, 1, 10, 6.0, b'def'))
    s.stage_dequeue('base', 'map', 1)
    s.stage_next_seq('map', 3)
    s.stage_skip('base', 'map', 7, False)
    s.stage_seen('map', (123, 4))
    s.stage_recv_state('spot1', 'art', 2, 'std_msgs/msg/String', 4, '6-7')
    s.stage_hold('spot1', 'art', 6, b'six')
    s.stage_hold('spot1', 'art', 7, b'seven')
    s.stage_release('spot1', 'art', 7)
    assert s.flush() == 10 and s.flush() == 0
    s.close()
    loaded = Store(path).load()
    assert loaded.queue == [('base', 'map', 2, 1, 10, 6.0, b'def')]
    assert loaded.next_seq == {'map': 3}
    assert loaded.skips == {('base', 'map'): (7, False)}
    assert loaded.seen == {'map': [(123, 4)]}
    row = loaded.recv[('spot1', 'art')]
    assert (row.cumulative, row.ranges, row.held) == (4, [(6, 7)], {6: b'six'})


def test_only_flushed_changes_survive_a_kill_9(tmp_path):
    path = str(tmp_path / 'k.sqlite3')
    code = textwrap.dedent(f'''
        import os, signal
        from achord_data_reporter.store import Store
        s = Store({path!r})
        for seq in range(1, 501):
            s.stage_enqueue(('base', 't', seq, 0, 1, 0.0, b'x' * 1000))
        s.stage_next_seq('t', 501)
        s.flush()
        s.stage_enqueue(('base', 't', 501, 0, 1, 0.0, b'lost'))
        s.stage_next_seq('t', 502)
        os.kill(os.getpid(), signal.SIGKILL)
    ''')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, '-c', code], env=env, timeout=60)
    assert proc.returncode == -9
    loaded = Store(path).load()
    assert len(loaded.queue) == 500 and loaded.next_seq == {'t': 501}


def test_replay_memory_is_a_ring_of_the_newest_identities(tmp_path):
    path = str(tmp_path / 'ring.sqlite3')
    s = Store(path, seen_capacity=3)
    for i in range(5):
        s.stage_seen('t', (i, i))
        s.flush()
    s.close()
    again = Store(path, seen_capacity=3)
    assert again.load().seen == {'t': [(2, 2), (3, 3), (4, 4)]}
    again.stage_seen('t', (9, 9))
    again.flush()
    again.close()
    assert Store(path, seen_capacity=3).load().seen == {'t': [(3, 3), (4, 4), (9, 9)]}


@pytest.mark.parametrize('content', [b'this is not a database at all' * 100, b''])
def test_corrupt_file_is_moved_aside_with_a_timestamp_not_deleted(tmp_path, content):
    path = tmp_path / 'bad.sqlite3'
    good = Store(str(path))
    good.stage_next_seq('t', 9)
    good.close()
    if content:
        path.write_bytes(content)
    else:
        with sqlite3.connect(path) as db:
            db.execute("UPDATE meta SET value = '99' WHERE key = 'schema'")
        db.close()
    logs = []
    s = Store(str(path), log=logs.append, stamp=lambda: '20260101T000000Z')
    aside = str(path) + '.corrupt-20260101T000000Z'
    assert s.moved_aside == aside and os.path.exists(aside)
    assert 'moved it to' in logs[0] and 'bad.sqlite3' in logs[0]
    assert s.load().next_seq == {}
    if content:
        assert open(aside, 'rb').read() == content


def test_second_node_on_the_same_file_is_a_clear_error(tmp_path):
    path = str(tmp_path / 'l.sqlite3')
    first = Store(path)
    with pytest.raises(StoreError, match='in use by another running node'):
        Store(path)
    first.close()
    Store(path).close()


def test_unusable_directory_is_a_clear_error(tmp_path):
    (tmp_path / 'file').write_text('x')
    with pytest.raises(StoreError, match='store_dir'):
        Store(str(tmp_path / 'file' / 'sub' / 'r.sqlite3'))


def test_in_memory_store_works_without_a_directory():
    s = Store('')
    s.stage_next_seq('t', 2)
    assert s.flush() == 1
    s.close()
