"""Runs a link source in its own thread so slow or dead radios never block a callback."""

from __future__ import annotations

import threading

from achord_comms_model.link_sources import LinkReport, LinkSource


class LinkPoller:
    """
    Polls `source` every period_s; the newest report waits in a one-slot mailbox.

    Only this thread touches the source; other threads read reports and counter snapshots.
    """

    def __init__(self, source: LinkSource, *, period_s: float) -> None:
        if not period_s > 0:
            raise ValueError(f'period_s = {period_s} must be > 0')
        self.source = source
        self._period_s = period_s
        self._lock = threading.Lock()
        self._latest: LinkReport | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='link-poller', daemon=True)
        self._counters: dict[str, int] = {}
        self.polls = 0

    def start(self) -> None:
        """Start polling."""
        self._thread.start()

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop polling and wait for the thread (a poll in progress ends by its timeout)."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout_s)

    def take(self) -> LinkReport | None:
        """Return the newest report not taken yet, or None."""
        with self._lock:
            report, self._latest = self._latest, None
        return report

    def counters(self) -> dict[str, int]:
        """Return the source's counters as of its last poll (safe from any thread)."""
        with self._lock:
            return dict(self._counters)

    def _run(self) -> None:
        while not self._stop.is_set():
            report = self.source.poll()
            with self._lock:
                self._latest = report
                self._counters = dict(self.source.counters)
                self.polls += 1
            self._stop.wait(self._period_s)
