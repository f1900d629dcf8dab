"""The serial link over a real pty: frames both ways, noise skipped, a dead line reported."""

import os
import queue
import random
import time
import tty

from achord_ncds.dispenser_protocol import Command, encode, Frame, Reply, reply, request
from achord_ncds.pty_dispenser import PtyDispenser
from achord_ncds.serial_link import LinkError, SerialLink
from achord_ncds.simulated_dispenser import SimulatedDispenser
import pytest

TIMEOUT_S = 5.0


def _get(frames, timeout_s=TIMEOUT_S):
    return frames.get(timeout=timeout_s)


@pytest.fixture
def served():
    server = PtyDispenser(SimulatedDispenser(rng=random.Random(3)))
    server.start()
    frames = queue.Queue()
    link = SerialLink(server.path, baud=115200, on_frame=frames.put)
    link.open()
    link.start()
    yield server, link, frames
    link.close()
    server.stop()


def test_drop_request_gets_its_reply_over_the_pty(served):
    _, link, frames = served
    assert link.send(request(Command.DROP, tag=1, slot=4))
    assert _get(frames) == reply(Reply.OK, tag=1, slot=4)
    assert link.send(request(Command.DROP, tag=2, slot=4))
    assert _get(frames) == reply(Reply.EMPTY, tag=2, slot=4)
    assert link.counters['frames_sent'] == 2


def test_status_reply_carries_every_slot(served):
    _, link, frames = served
    link.send(request(Command.STATUS, tag=5))
    assert _get(frames) == reply(Reply.OK, tag=5, data=bytes(6))


def test_noise_on_the_line_is_skipped_and_counted(served):
    server, link, frames = served
    server.inject(b'\x00\xa5\x01\x02' + encode(Frame(Reply.JAMMED, 1)) + b'\xff\xa5')
    assert _get(frames) == Frame(Reply.JAMMED, 1)
    deadline = time.monotonic() + TIMEOUT_S
    # The trailing start byte is given up after the idle flush.
    while link.parser_counters['truncated'] == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    counters = link.parser_counters
    assert counters['truncated'] == 1 and counters['discarded_bytes'] >= 6


def test_missing_device_is_a_link_error_naming_the_path(tmp_path):
    path = str(tmp_path / 'ttyNOPE')
    link = SerialLink(path, baud=115200, on_frame=lambda frame: None)
    with pytest.raises(LinkError, match=f'cannot open {path}: No such file or directory'):
        link.open()


def test_a_file_that_is_not_a_tty_is_refused(tmp_path):
    path = tmp_path / 'plain'
    path.write_bytes(b'')
    with pytest.raises(LinkError, match='cannot configure .* as a serial line'):
        SerialLink(str(path), baud=115200, on_frame=lambda frame: None).open()


def test_unsupported_baud_is_refused():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        with pytest.raises(LinkError, match='baud 1234 is not supported'):
            SerialLink(os.ttyname(slave), baud=1234, on_frame=lambda f: None).open()
    finally:
        os.close(master)
        os.close(slave)


def test_send_while_the_line_is_closed_is_counted_not_raised():
    link = SerialLink('/nonexistent', baud=115200, on_frame=lambda frame: None)
    assert link.send(Frame(Command.STATUS)) is False
    assert link.counters['write_errors'] == 1 and not link.link_up


def test_closing_twice_is_harmless(served):
    server, link, _ = served
    link.close()
    link.close()
    server.stop()
    assert not link.link_up


def test_a_line_that_went_away_is_reopened_when_the_device_is_back(tmp_path):
    # A udev-style symlink (/dev/serial/by-id/...) pointing at a pty: unplug, then replug.
    path = str(tmp_path / 'ttyDISPENSER')
    first = PtyDispenser(SimulatedDispenser(rng=random.Random(0)))
    first.start()
    os.symlink(first.path, path)
    frames = queue.Queue()
    link = SerialLink(path, baud=115200, on_frame=frames.put, reopen_s=0.05)
    link.open()
    link.start()
    second = PtyDispenser(SimulatedDispenser(rng=random.Random(0)))
    try:
        first.stop()
        deadline = time.monotonic() + TIMEOUT_S
        while link.link_up and time.monotonic() < deadline:
            time.sleep(0.01)
        assert not link.link_up and link.counters['read_errors'] == 1
        assert link.send(request(Command.STATUS, tag=1)) is False
        second.start()
        os.remove(path)
        os.symlink(second.path, path)
        while not link.link_up and time.monotonic() < deadline + TIMEOUT_S:
            time.sleep(0.01)
        assert link.link_up and link.counters['reopens'] == 1
        assert link.send(request(Command.STATUS, tag=2))
        assert _get(frames) == reply(Reply.OK, tag=2, data=bytes(6))
    finally:
        link.close()
        second.stop()
