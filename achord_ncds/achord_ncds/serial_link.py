"""
The serial line to the dispenser: owns the file descriptor and the reader thread (no rclpy).

Bytes are read in their own thread, decoded by `FrameParser`, and each frame handed to a
callback (the node puts it on a queue for its timer). A partial frame followed by silence is
given up after `idle_flush_s`, so a lost byte cannot hide the next reply. A read error closes
the line; it is reopened every `reopen_s` until it works again.
"""

from __future__ import annotations

import os
import select
import termios
import threading
import tty
from typing import Callable

from achord_ncds.dispenser_protocol import encode, Frame, FrameParser

BAUD_RATES = {9600: termios.B9600, 19200: termios.B19200, 38400: termios.B38400,
              57600: termios.B57600, 115200: termios.B115200}


class LinkError(OSError):
    """The serial device cannot be opened or configured."""


def configure_raw(fd: int, baud: int) -> None:
    """Put a tty in raw mode (no echo, no line editing, 8N1) at the given speed."""
    if baud not in BAUD_RATES:
        raise LinkError(f'baud {baud} is not supported (one of: '
                        f"{', '.join(str(b) for b in BAUD_RATES)})")
    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    attrs[2] |= termios.CLOCAL | termios.CREAD
    attrs[4] = attrs[5] = BAUD_RATES[baud]
    termios.tcsetattr(fd, termios.TCSANOW, attrs)


class SerialLink:
    """One serial line carrying dispenser frames both ways."""

    def __init__(self, path: str, *, baud: int, on_frame: Callable[[Frame], None],
                 idle_flush_s: float = 0.05, reopen_s: float = 1.0) -> None:
        self._path = path
        self._baud = baud
        self._on_frame = on_frame
        self._idle_flush_s = idle_flush_s
        self._reopen_s = reopen_s
        self._fd: int | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._parser = FrameParser()
        self.counters: dict[str, int] = {'frames_sent': 0, 'write_errors': 0, 'read_errors': 0,
                                         'reopens': 0}

    @property
    def link_up(self) -> bool:
        """Return whether the device is open."""
        return self._fd is not None

    @property
    def parser_counters(self) -> dict[str, int]:
        """Return the frame parser's counters (discarded bytes, bad CRCs, ...)."""
        return dict(self._parser.counters)

    def open(self) -> None:
        """Open and configure the device; raise LinkError with the reason when it fails."""
        try:
            fd = os.open(self._path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as error:
            raise LinkError(f'cannot open {self._path}: {error.strerror}') from error
        try:
            configure_raw(fd, self._baud)
        except (termios.error, LinkError) as error:
            os.close(fd)
            raise LinkError(f'cannot configure {self._path} as a serial line: {error}') \
                from error
        with self._lock:
            self._fd = fd

    def start(self) -> None:
        """Start the reader thread."""
        self._thread = threading.Thread(target=self._run, name='ncds-serial', daemon=True)
        self._thread.start()

    def send(self, frame: Frame) -> bool:
        """Write one frame; return False (and count it) when the line is down or fails."""
        data = encode(frame)
        with self._lock:
            if self._fd is None:
                self.counters['write_errors'] += 1
                return False
            try:
                written = os.write(self._fd, data)
            except OSError:
                written = -1
            if written != len(data):
                self.counters['write_errors'] += 1
                return False
            self.counters['frames_sent'] += 1
            return True

    def close(self) -> None:
        """Stop the reader thread and close the device."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._close_fd()

    def _close_fd(self) -> None:
        with self._lock:
            if self._fd is not None:
                os.close(self._fd)
                self._fd = None

    def _run(self) -> None:
        while not self._stop.is_set():
            fd = self._fd
            if fd is None:
                if self._stop.wait(self._reopen_s):
                    return
                try:
                    self.open()
                    self.counters['reopens'] += 1
                except LinkError:
                    continue
                continue
            try:
                ready, _, _ = select.select([fd], [], [], self._idle_flush_s)
                if not ready:
                    if self._parser.pending:
                        self._deliver(self._parser.flush())
                    continue
                data = os.read(fd, 4096)
            except BlockingIOError:
                continue
            except (OSError, ValueError):
                data = b''
            if not data:
                # EOF or error: the device went away (unplugged, pty closed).
                self.counters['read_errors'] += 1
                self._close_fd()
                continue
            self._deliver(self._parser.feed(data))

    def _deliver(self, frames: list[Frame]) -> None:
        for frame in frames:
            self._on_frame(frame)
