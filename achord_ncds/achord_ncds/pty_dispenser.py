"""
The simulated dispenser behind a pseudo-terminal, so the driver talks to it over a real tty.

`path` is the terminal the driver opens like a USB serial adapter; this side's thread reads
requests from the other end and writes the device's replies back. Used by the tests and by
the node's `serial_port: sim` mode.
"""

from __future__ import annotations

import os
import select
import threading
import tty

from achord_ncds.simulated_dispenser import SimulatedDispenser


class PtyDispenser:
    """A SimulatedDispenser serving one pty."""

    def __init__(self, device: SimulatedDispenser) -> None:
        self.device = device
        self._master, self._slave = os.openpty()
        # Raw at once: a cooked pty echoes and rewrites bytes before the driver configures it.
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name='ncds-sim-dispenser', daemon=True)

    def start(self) -> None:
        """Start answering requests."""
        self._thread.start()

    def inject(self, data: bytes) -> None:
        """Write raw bytes towards the driver (line noise in tests)."""
        with self._lock:
            os.write(self._master, data)

    def stop(self) -> None:
        """Stop the thread and close both ends (idempotent)."""
        if self._stop.is_set():
            return
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        os.close(self._master)
        os.close(self._slave)

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.05)
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            with self._lock:
                reply = self.device.feed(data)
                if reply:
                    os.write(self._master, reply)
