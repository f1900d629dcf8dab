"""
Start a set of node processes, tag their output, and always stop all of them.

There is no `launch` on PyPI, so the mission needs its own small supervisor. It is written for
the one thing a mission needs: every child is stopped (SIGINT, then SIGKILL after a grace
period) whatever happens to the parent, and a child that dies early is noticed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Callable, IO, Mapping, Sequence


@dataclass(frozen=True)
class ProcessSpec:
    """One child process: a display name, its argv and extra environment."""

    name: str
    argv: Sequence[str]
    env: Mapping[str, str] = field(default_factory=dict)


class ProcessGroup:
    """Children started together and stopped together; use as a context manager."""

    def __init__(self, specs: Sequence[ProcessSpec], *,
                 output: Callable[[str, str], None] | None = None,
                 grace_s: float = 5.0) -> None:
        names = [spec.name for spec in specs]
        if len(set(names)) != len(names):
            raise ValueError(f'process names must be unique, got {names}')
        self._specs = list(specs)
        self._output = output or _print_tagged
        self._grace_s = grace_s
        self._procs: dict[str, subprocess.Popen] = {}
        self._readers: list[threading.Thread] = []

    def __enter__(self) -> 'ProcessGroup':
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Start every child; if one cannot start, stop those already running and re-raise."""
        try:
            for spec in self._specs:
                env = dict(os.environ)
                env.update(spec.env)
                proc = subprocess.Popen(
                    list(spec.argv), env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                    stdin=subprocess.DEVNULL, text=True, bufsize=1, start_new_session=True)
                self._procs[spec.name] = proc
                reader = threading.Thread(target=self._pump, args=(spec.name, proc.stdout),
                                          name=f'output-{spec.name}', daemon=True)
                reader.start()
                self._readers.append(reader)
        except OSError:
            self.stop()
            raise

    def exited(self) -> dict[str, int]:
        """Return the children that have exited, with their exit codes."""
        return {name: proc.returncode for name, proc in self._procs.items()
                if proc.poll() is not None}

    def wait(self, name: str, timeout_s: float) -> int | None:
        """Wait up to timeout_s for a child to exit; return its code, or None if still running."""
        try:
            return self._procs[name].wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> dict[str, int]:
        """Interrupt every child, kill those still running after the grace period, reap all."""
        for proc in self._procs.values():
            if proc.poll() is None:
                _signal_group(proc, signal.SIGINT)
        deadline = time.monotonic() + self._grace_s
        for proc in self._procs.values():
            remaining = max(0.0, deadline - time.monotonic())
            try:
                proc.wait(timeout=remaining)
            except subprocess.TimeoutExpired:
                _signal_group(proc, signal.SIGKILL)
                proc.wait()
        for reader in self._readers:
            reader.join(timeout=1.0)
        return {name: proc.returncode for name, proc in self._procs.items()}

    def _pump(self, name: str, stream: IO[str]) -> None:
        for line in stream:
            self._output(name, line.rstrip('\n'))
        stream.close()


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:
        pass


def _print_tagged(name: str, line: str) -> None:
    sys.stdout.write(f'[{name}] {line}\n')
    sys.stdout.flush()
