"""The mission's process supervisor tags output and always stops every child."""

import sys
import threading
import time

from achord_sim.process_group import ProcessGroup, ProcessSpec
import pytest


def _collector():
    lines = []
    lock = threading.Lock()

    def output(name, line):
        with lock:
            lines.append((name, line))
    return lines, output


def test_children_output_is_tagged_by_name():
    lines, output = _collector()
    specs = [ProcessSpec('a', [sys.executable, '-c', 'print("hello from a")']),
             ProcessSpec('b', [sys.executable, '-c', 'import os; print(os.environ["X"])'],
                         env={'X': 'env reaches b'})]
    with ProcessGroup(specs, output=output) as group:
        assert group.wait('a', 30) == 0 and group.wait('b', 30) == 0
    assert ('a', 'hello from a') in lines
    assert ('b', 'env reaches b') in lines


def test_stop_interrupts_then_kills_a_child_that_ignores_sigint():
    stubborn = ('import signal, time\n'
                'signal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                'print("ready", flush=True)\n'
                'time.sleep(600)\n')
    lines, output = _collector()
    group = ProcessGroup([ProcessSpec('stubborn', [sys.executable, '-c', stubborn])],
                         output=output, grace_s=0.5)
    group.start()
    deadline = time.monotonic() + 30
    while ('stubborn', 'ready') not in lines and time.monotonic() < deadline:
        time.sleep(0.05)
    codes = group.stop()
    assert codes['stubborn'] == -9


def test_a_child_that_exits_early_is_reported():
    group = ProcessGroup([ProcessSpec('quitter', [sys.executable, '-c', 'raise SystemExit(3)']),
                          ProcessSpec('sleeper', [sys.executable, '-c',
                                                  'import time; time.sleep(600)'])],
                         output=lambda name, line: None)
    with group:
        assert group.wait('quitter', 30) == 3
        assert group.exited() == {'quitter': 3}


def test_duplicate_names_are_rejected():
    with pytest.raises(ValueError, match='unique'):
        ProcessGroup([ProcessSpec('x', ['true']), ProcessSpec('x', ['true'])])


def test_a_missing_program_stops_the_children_already_started():
    group = ProcessGroup([ProcessSpec('sleeper', [sys.executable, '-c',
                                                  'import time; time.sleep(600)']),
                          ProcessSpec('missing', ['/nonexistent/program'])],
                         output=lambda name, line: None)
    with pytest.raises(OSError):
        group.start()
    assert group.exited()['sleeper'] != 0
