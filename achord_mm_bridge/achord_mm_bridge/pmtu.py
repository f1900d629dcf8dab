"""
Packetization-layer path MTU discovery (DPLPMTUD, RFC 8899) for one peer link, without I/O.

The bridge sends datagrams of at most `size` bytes (UDP payload) to a peer. `size` starts at
the base (`datagram_bytes`, assumed to cross every path) and is raised only by a *probe*
that the peer acknowledged: a PROBE frame padded to a candidate size, sent with DF set (the
transport's socket uses IP_PMTUDISC_PROBE, so the kernel neither fragments nor caps it).
The engine builds and sends the probes; this module only decides, from what it is told:

    poll(now, heard_at) -> size to probe now (or None); sent(size, now, timeout) -> id
    acked(id, size, now)          the peer acknowledged probe `id` of `size` bytes
    too_big(size, now)            the local stack refused a datagram of `size` (EMSGSIZE)
    data_lost(size) / data_delivered(size)   DATA datagrams found lost / acknowledged

States (RFC 8899 section 5.2): DISABLED (no discovery: `size` is the base); BASE (confirm
that a base-size probe crosses); SEARCHING (binary search between the largest size
acknowledged and the smallest known to fail, trying `maximum` first); SEARCH_COMPLETE
(re-search after `raise_s`, in case the path grew); ERROR (not even a base-size probe was
acknowledged: stay at the base, try again after `error_retry_s`).

A size fails after `max_probes` probes of it were lost, or at once when the local stack
refuses it. A probe counts as lost only once its timeout passed *and* the peer was heard
after that (`heard_at`): a silent peer (an outage) says nothing about sizes.

Black holes (the path shrank: a route change, a tunnel): `black_hole_losses` DATA datagrams
larger than the base found lost in a row, none acknowledged in between, make the link
confirm its size with probes of that size; if `max_probes` of those are lost while the peer
is heard, the link falls back to the base and searches again below the size that failed.
A local EMSGSIZE for a datagram of the size in use falls back at once. The engine rebuilds
in-flight datagrams that no longer fit (engine.py).
"""

from __future__ import annotations

from collections import Counter
import enum
import math

#: Probes of one size lost in a row before that size counts as too big (RFC 8899 MAX_PROBES).
MAX_PROBES = 3
#: A completed search starts again after this long (RFC 8899's PMTU_RAISE_TIMER), s.
RAISE_S = 600.0
#: After ERROR (no base-size probe acknowledged) BASE is tried again after this long, s.
ERROR_RETRY_S = 30.0
#: DATA datagrams above the base lost in a row (none acknowledged) before the size in use is
#: confirmed with probes. Random loss on a radio rarely loses this many between two ACKs.
BLACK_HOLE_LOSSES = 16
#: Probe ids remembered for matching their acknowledgements.
_RECENT = 16


class State(enum.Enum):
    """RFC 8899's DPLPMTUD states."""

    DISABLED = 'disabled'
    BASE = 'base'
    SEARCHING = 'searching'
    SEARCH_COMPLETE = 'search_complete'
    ERROR = 'error'


class _Probe:
    __slots__ = ('probe_id', 'size', 'deadline')

    def __init__(self, probe_id: int, size: int, deadline: float) -> None:
        self.probe_id = probe_id
        self.size = size
        self.deadline = deadline


class PathMtu:
    """The datagram size towards one peer, discovered by probes (see the module docstring)."""

    def __init__(self, base: int, maximum: int, *, max_probes: int = MAX_PROBES,
                 raise_s: float = RAISE_S, error_retry_s: float = ERROR_RETRY_S,
                 black_hole_losses: int = BLACK_HOLE_LOSSES) -> None:
        if not 1 <= base <= maximum:
            raise ValueError(f'path MTU sizes need 1 <= base ({base}) <= maximum ({maximum})')
        if max_probes < 1 or black_hole_losses < 1:
            raise ValueError('max_probes and black_hole_losses must be >= 1')
        self.base = base
        self.maximum = maximum
        self.max_probes = max_probes
        self.raise_s = raise_s
        self.error_retry_s = error_retry_s
        self.black_hole_losses = black_hole_losses
        self.state = State.DISABLED
        #: The largest datagram sent now (UDP payload bytes).
        self.size = base
        self.counters: Counter[str] = Counter()
        self._low = base            # largest size acknowledged in this search
        self._high = maximum + 1    # smallest size known not to cross
        self._candidate = base
        self._target = 0            # the size the failures below count for
        self._failures = 0          # probes of _target lost in a row
        self._probe: _Probe | None = None
        self._recent: dict[int, int] = {}
        self._next_id = 1
        self._timer = math.inf      # SEARCH_COMPLETE: raise; ERROR: retry
        self._confirming = False
        self._big_losses = 0

    # -- state ------------------------------------------------------------------------------

    @property
    def active(self) -> bool:
        """Return whether discovery runs (not DISABLED)."""
        return self.state is not State.DISABLED

    @property
    def confirming(self) -> bool:
        """Return whether the size in use is being confirmed (a black hole is suspected)."""
        return self._confirming

    def enable(self, now: float) -> None:
        """Start discovery (the socket sets DF); nothing to discover if maximum == base."""
        if self.state is State.DISABLED and self.maximum > self.base:
            self._enter_base(self.maximum + 1)

    def disable(self) -> None:
        """Stop discovery and send at the base size (the socket fragments again)."""
        self.state = State.DISABLED
        self.size = self.base
        self._probe = None
        self._confirming = False

    def _enter_base(self, high: int) -> None:
        self.state = State.BASE
        self.size = self.base
        self._low = self.base
        self._high = max(self.base + 1, min(high, self.maximum + 1))
        self._candidate = self.base
        self._probe = None
        self._recent.clear()
        self._confirming = False
        self._big_losses = 0
        self._timer = math.inf

    def _enter_searching(self, now: float, *, first: bool) -> None:
        self.state = State.SEARCHING
        if first and self._high == self.maximum + 1:
            self._candidate = self.maximum  # most paths carry the largest size: one probe
        else:
            self._next_candidate(now)

    def _next_candidate(self, now: float) -> None:
        if self._high - self._low <= 1:
            self.state = State.SEARCH_COMPLETE
            self._timer = now + self.raise_s
            self.counters['searches_complete'] += 1
            return
        self._candidate = (self._low + self._high) // 2

    def _wanted(self) -> int:
        """Return the size the next probe should have (0: none wanted)."""
        if self._confirming:
            return self.size
        if self.state is State.BASE:
            return self.base
        if self.state is State.SEARCHING:
            return self._candidate
        return 0

    # -- events -----------------------------------------------------------------------------

    def poll(self, now: float, heard_at: float) -> int | None:
        """Return the size of a probe to send now, or None; handles timeouts and timers."""
        if self.state is State.DISABLED:
            return None
        probe = self._probe
        if probe is not None:
            if now < probe.deadline or heard_at < probe.deadline:
                return None  # not due, or the peer said nothing since: no verdict
            self._probe = None
            self.counters['probes_lost'] += 1
            if probe.size == self._target:
                self._failures += 1
                if self._failures >= self.max_probes:
                    self._failed(probe.size, now)
        if not self._confirming and now >= self._timer:
            if self.state is State.SEARCH_COMPLETE:
                self._low = self.size
                self._high = self.maximum + 1
                self._timer = math.inf
                self._enter_searching(now, first=True)
                self.counters['searches_raised'] += 1
            elif self.state is State.ERROR:
                self._enter_base(self._high)
        wanted = self._wanted()
        if not wanted:
            return None
        if wanted != self._target:
            self._target = wanted
            self._failures = 0
        return wanted

    def _failed(self, size: int, now: float) -> None:
        """`max_probes` probes of `size` were lost."""
        self._failures = 0
        if self._confirming:
            self.counters['black_holes'] += 1
            self._enter_base(size)
        elif self.state is State.BASE:
            self.state = State.ERROR
            self._timer = now + self.error_retry_s
            self.counters['base_unconfirmed'] += 1
        elif self.state is State.SEARCHING:
            self._high = min(self._high, size)
            self._next_candidate(now)

    def sent(self, size: int, now: float, timeout_s: float) -> int:
        """Record a probe of `size` bytes sent now; return its id (it goes on the wire)."""
        probe_id = self._next_id
        self._next_id = self._next_id % 0xFFFFFFFF + 1  # never 0: 0 means "no probe"
        self._probe = _Probe(probe_id, size, now + timeout_s)
        self._recent[probe_id] = size
        if len(self._recent) > _RECENT:
            del self._recent[next(iter(self._recent))]
        self.counters['probes_sent'] += 1
        return probe_id

    def acked(self, probe_id: int, size: int, now: float) -> bool:
        """
        Take the peer's acknowledgement of probe `probe_id`, which arrived as `size` bytes.

        Return whether it was one of ours (unknown ids and sizes other than sent are ignored).
        """
        if self._recent.get(probe_id) != size or self.state is State.DISABLED:
            self.counters['acks_ignored'] += 1
            return False
        del self._recent[probe_id]
        self.counters['probes_acked'] += 1
        probe = self._probe
        if probe is not None and probe.size <= size:
            self._probe = None
        if size >= self._target:
            self._failures = 0
        if self._confirming and size >= self.size:
            self._confirming = False
            self._big_losses = 0
            self.counters['confirmed'] += 1
        if self.state in (State.BASE, State.ERROR):
            if size >= self.base:
                self._timer = math.inf
                self._enter_searching(now, first=True)
            return True
        if size > self._low:
            self._low = size
            self._high = max(self._high, size + 1)
            if size > self.size:
                self.size = size
                self.counters['raised'] += 1
        if self.state is State.SEARCHING and not self._confirming and \
                size >= self._candidate:
            self._next_candidate(now)
        return True

    def too_big(self, size: int, now: float) -> None:
        """Take a local refusal (EMSGSIZE) of a datagram of `size` bytes: it cannot leave."""
        if self.state is State.DISABLED:
            return
        self.counters['too_big'] += 1
        if size <= self.base:
            # The configured floor does not fit the local interface: nothing to fall back to.
            self.counters['base_too_big'] += 1
            self._probe = None
            self._confirming = False
            self.state = State.ERROR
            self.size = self.base
            self._timer = now + self.error_retry_s
            return
        if size <= self.size:
            self.counters['black_holes'] += 1
            self._enter_base(size)
            return
        self._high = min(self._high, size)
        probe = self._probe
        if probe is not None and probe.size >= size:
            self._probe = None
        if self.state is State.SEARCHING and self._candidate >= self._high:
            self._failures = 0
            self._next_candidate(now)

    def data_lost(self, size: int) -> None:
        """Take a DATA datagram of `size` bytes found lost (queued for retransmission)."""
        if size <= self.base or size > self.size or self._confirming or \
                self.state not in (State.SEARCHING, State.SEARCH_COMPLETE):
            return
        self._big_losses += 1
        if self._big_losses >= self.black_hole_losses:
            self._confirming = True
            self.counters['black_holes_suspected'] += 1

    def data_delivered(self, size: int) -> None:
        """Take a DATA datagram of `size` bytes acknowledged: that size crosses."""
        if size <= self.base:
            return
        self._big_losses = 0
        if self._confirming and size >= self.size:
            self._confirming = False
            self.counters['confirmed'] += 1

    def next_event(self, now: float, heard_at: float) -> float:
        """Return when `poll` may have something to do (inf: not before the next event)."""
        if self.state is State.DISABLED:
            return math.inf
        probe = self._probe
        if probe is not None:
            return probe.deadline if heard_at >= probe.deadline or now < probe.deadline \
                else math.inf
        if self._wanted():
            return now
        return self._timer
