"""
The mission's progress while it runs: one status block, refreshed in place on a terminal.

`Board` follows the run's raw logs as they grow (`Tail` reads only the new lines of a file):
each robot's behaviour state and backlog (the base's recorder log), radios left in its
dispenser, and its bottleneck SNR to the base (the world's track). `lines` renders the block;
`redraw` is what a terminal gets (cursor back up over the previous block). Pure apart from
reading the files. `Display` decides where a run's output goes: the block on a terminal,
scrolling lines with a status line every 10 s elsewhere (CI), only the result when quiet, and
everything to mission.log.
"""

from __future__ import annotations

import collections
import json
import math
import pathlib
import sys
from typing import Any, Sequence

from achord_sim import run_log

#: How many of a child's last output lines a failure report shows.
RECENT_LINES = 4


class Tail:
    """Reads the complete lines appended to a file since the last call."""

    def __init__(self, path: pathlib.Path) -> None:
        self.path = path
        self._offset = 0
        self._partial = ''

    def new_rows(self) -> list[dict[str, Any]]:
        """Return the documents of the lines appended since the last call."""
        try:
            with open(self.path, encoding='utf-8') as stream:
                stream.seek(self._offset)
                text = stream.read()
                self._offset = stream.tell()
        except OSError:
            return []
        text = self._partial + text
        lines = text.split('\n')
        self._partial = lines.pop()
        rows = []
        for line in lines:
            try:
                doc = json.loads(line)
            except ValueError:
                continue
            if isinstance(doc, dict):
                rows.append(doc)
        return rows


class Board:
    """What the status block shows, per robot, from the run's logs."""

    def __init__(self, run_dir: pathlib.Path, robots: Sequence[str]) -> None:
        self.robots = list(robots)
        self._robots_log = Tail(run_dir / run_log.ROBOTS)
        self._track = Tail(run_dir / run_log.WORLD_TRACK)
        self._deliveries = Tail(run_dir / run_log.DELIVERIES)
        self.state = {r: {'mode': '-', 'backlog': None, 'radios_left': None, 'snr_db': None,
                          'hops': None, 'delivered': 0} for r in self.robots}
        self.radios = 0

    def update(self) -> None:
        """Read what the logs gained since the last update."""
        for row in self._robots_log.new_rows():
            mine = self.state.get(row.get('robot', ''))
            if mine is None:
                continue
            if row.get('kind') == 'buffer':
                mine['backlog'] = int(row.get('total_bytes', 0))
            elif row.get('kind') == 'behavior':
                mine['mode'] = str(row.get('state', '-'))
            elif row.get('kind') == 'ncds':
                mine['radios_left'] = int(row.get('remaining', 0))
        rows = self._track.new_rows()
        if rows:
            last = rows[-1]
            self.radios = len(last.get('radios', {}))
            for robot, route in last.get('routes', {}).items():
                if robot in self.state:
                    self.state[robot]['snr_db'] = route.get('snr_db')
                    self.state[robot]['hops'] = route.get('hops')
        for row in self._deliveries.new_rows():
            mine = self.state.get(row.get('robot', ''))
            if mine is not None and not row.get('dup'):
                mine['delivered'] += 1

    def lines(self, elapsed_s: float) -> list[str]:
        """Return the status block: a header, then a line per robot."""
        out = [f'[mission] {elapsed_s:6.0f} s elapsed, {self.radios} radios in the mesh',
               f"  {'robot':<8}{'mode':<11}{'backlog':>10}{'radios left':>12}"
               f"{'SNR to base':>13}{'hops':>5}{'delivered':>10}"]
        for robot in self.robots:
            s = self.state[robot]
            backlog = '-' if s['backlog'] is None else f"{s['backlog'] / 1000:.0f} kB"
            left = '-' if s['radios_left'] is None else str(s['radios_left'])
            snr = 'no route' if s['snr_db'] is None else f"{s['snr_db']:.1f} dB"
            hops = '-' if s['hops'] is None else str(s['hops'])
            out.append(f"  {robot:<8}{s['mode']:<11}{backlog:>10}{left:>12}{snr:>13}"
                       f"{hops:>5}{s['delivered']:>10}")
        return out

    def one_line(self, elapsed_s: float) -> str:
        """Return the block as one log line (for a log that is not a terminal)."""
        parts = []
        for robot in self.robots:
            s = self.state[robot]
            backlog = '-' if s['backlog'] is None else f"{s['backlog'] / 1000:.0f}kB"
            snr = '-' if s['snr_db'] is None else f"{s['snr_db']:.0f}dB"
            parts.append(f"{robot} {s['mode']} {backlog} {snr}")
        return f'[mission] {elapsed_s:.0f} s: ' + '; '.join(parts)


def redraw(lines: Sequence[str], previous: int) -> str:
    """Return the text that replaces a block of `previous` lines on a terminal with lines."""
    up = f'\x1b[{previous}F' if previous else ''
    return up + ''.join(f'\x1b[2K{line}\n' for line in lines)


class Display:
    """Where a run's output goes: the status block on a terminal, log lines, or nothing."""

    def __init__(self, *, quiet: bool, tty: bool, log_file: pathlib.Path) -> None:
        self.quiet, self.tty = quiet, tty
        self._log = open(log_file, 'a', encoding='utf-8')
        self._board: Board | None = None
        self._drawn = 0
        self._last_line = -math.inf
        self._recent: dict[str, collections.deque[str]] = {}

    def follow(self, board: Board | None) -> None:
        """Show this board (None: stop showing one)."""
        self._board, self._drawn = board, 0

    def process_output(self, name: str, line: str) -> None:
        """Take one line of a child's output: to mission.log, and on screen unless hidden."""
        self._log.write(f'[{name}] {line}\n')
        self._recent.setdefault(name, collections.deque(maxlen=RECENT_LINES)).append(line)
        if not self.quiet and not self.tty:
            sys.stdout.write(f'[{name}] {line}\n')
            sys.stdout.flush()

    def recent(self, name: str) -> list[str]:
        """Return a child's last lines of output (what a failure report shows of it)."""
        return list(self._recent.get(name, ()))

    def say(self, text: str, *, always: bool = False) -> None:
        """Print a line of the mission's own (the result is printed even when quiet)."""
        self._log.write(text + '\n')
        self._log.flush()
        if always or not self.quiet:
            try:
                if self.tty and self._drawn:
                    sys.stdout.write('\n')
                    self._drawn = 0
                print(text, flush=True)
            except OSError:  # the terminal went away: mission.log has it
                pass

    def tick(self, elapsed_s: float) -> None:
        """Refresh the status block (terminal) or print a status line every 10 s (log)."""
        if self._board is None:
            return
        self._board.update()
        if self.quiet:
            return
        if self.tty:
            lines = self._board.lines(elapsed_s)
            sys.stdout.write(redraw(lines, self._drawn))
            sys.stdout.flush()
            self._drawn = len(lines)
        elif elapsed_s - self._last_line >= 10.0:
            self._last_line = elapsed_s
            print(self._board.one_line(elapsed_s), flush=True)

    def close(self) -> None:
        """Close mission.log."""
        self._log.close()
