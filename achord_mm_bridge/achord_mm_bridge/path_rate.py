"""
What the path to one peer carries: the rate a peer link sends at, within its budget.

A radio channel loses frames at random (10-20 % is common) and that is not congestion; a
shared bottleneck (the base's port, a relay radio) that several robots fill is. The two look
alike to a loss counter and differ in the round trip: a queue that builds in front of a
bottleneck delays every datagram behind it, random loss delays none. So the estimate is
driven by two measurements and never by loss:

- the round trip of first transmissions (Karn), against the smallest one seen in the last
  `min_rtt_window_s` (the path without a queue): the difference is the queueing delay;
- the delivery rate, as BBR samples it: wire bytes acknowledged between a datagram's send
  and its ACK, over that interval. While data waits, a path that delivers less than
  `overload_ratio` of the send rate is overloaded whatever the round trip says (a queue full
  before the first sample was taken inflates the minimum round trip); random radio loss
  never takes half of what is sent.

Once per control interval (about one round trip): a queueing delay above `target_delay_s`
in `confirm_intervals` intervals in a row (one noisy interval, a busy receiver, is not a
queue) means the path carries less than we send, and the rate drops by `decrease`; an
overloaded path sets it to `(1 - decrease)` of what it delivered, at once to about our
share, in the first interval that shows it (robots healed together overfill a shared
port's queue within the round trip a confirmation waits); one of the next `undo_samples`
delivery samples showing the old rate carried undoes that cut (ACKs bunched on a slow
link, not an overload). Otherwise, while data waits, the rate grows by `budget * interval /
ramp_s` (a path that clears is back at the budget within `ramp_s`). The increase is additive
and the decrease multiplicative with no floor from the past (a floor at what the path once
delivered would keep a sender that was ahead ahead), so senders sharing one bottleneck
converge to equal shares (in proportion to their budgets when budgets differ). After a
decrease the next round trip's samples still saw the old queue: decisions wait one round
trip.

A minimum round trip measured behind a queue (a latecomer's, or everyone's after several
robots opened at once) hides that queue: the sender with the true minimum sees it forever
and sits at the floor while the others take the path. So, as LEDBAT++ does, a sender that
has seen a queue (a confirmed decrease, or the end of its start-up) slows down to
`slowdown_fraction` of its rate for `slowdown_rtts` round trips (with their queue, each
counted as at most `slowdown_max_rtt_s`: a queue of seconds is not drained by one sender),
every `slowdown_spacing` times as long as one slowdown lasts (about a tenth of the time),
then resumes at the rate it had. While it is slow the queue it holds drains and its minimum
round trip comes down to the empty path's. Not to the floor: the ARQ still has to carry the
retransmissions of what was in flight.

A sender that keeps a tail-dropping queue full by itself, with every round trip it ever
measured taken behind it, sees no queueing delay, and its loss, all tail drop, excuses the
overload rule (what survives the measured loss is what it delivers). So a slowdown goes to
`slowdown_fraction` of the smaller of the rate and what the path delivered (a sender at 8x
its share slowed to a quarter of its rate still overfills the queue); when it finds the
minimum round trip lower by more than half the target, the rate was set against a base that
held a queue and the link resumes at what the path delivered before it, not above. And a
sender that saw no queue but whose path, while data waited, delivered under
`probe_delivery_fraction` of its rate still slows down now and then, as BBR's ProbeRTT does,
ever more rarely while its slowdowns find nothing: the gap doubles each time, up to
`probe_spacing_max_s` (heavy random loss costs about 1 % of the rate; a path that delivers
what it is sent, as one at its budget below its share, is never probed). A path that
delivered under `overload_ratio` of its rate, whatever the loss, is probed sooner: after
1, 2, 4... times the last slowdown's length, doubling while such probes find nothing (a
latecomer whose first probe came while other traffic held the queue full otherwise sent at
its budget for the nine slowdowns' length until the next).

A link starts at `initial_fraction` of its budget (at least `initial_min_bytes_per_s`) and
grows by `startup_growth` (1.5) per round trip until the first sign of a queue.

Pure: time comes in as `now`; no sockets, no clock.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math


@dataclass(frozen=True)
class PathRateConfig:
    """Tuning of the estimator (defaults suit a radio link of 1-100 ms round trip)."""

    target_delay_s: float = 0.04
    decrease: float = 0.2
    ramp_s: float = 2.0
    min_rate_fraction: float = 0.01
    min_rate_bytes_per_s: float = 2000.0
    min_interval_s: float = 0.02
    min_rtt_window_s: float = 10.0
    overload_ratio: float = 0.5
    confirm_intervals: int = 2
    initial_fraction: float = 1 / 16
    startup_growth: float = 1.5
    initial_min_bytes_per_s: float = 16384.0
    slowdown_rtts: float = 2.0
    slowdown_spacing: float = 9.0
    slowdown_max_rtt_s: float = 0.5
    slowdown_fraction: float = 0.25
    delay_filter_samples: int = 4
    validated_fraction: float = 0.5
    validation_window_s: float = 1.0
    probe_spacing_max_s: float = 10.0
    probe_delivery_fraction: float = 0.75
    undo_samples: int = 2

    def __post_init__(self) -> None:
        """Reject tunings that cannot work."""
        if not self.target_delay_s > 0:
            raise ValueError(f'target_delay_s {self.target_delay_s} must be > 0')
        if not 0 < self.decrease < 1:
            raise ValueError(f'decrease {self.decrease} must be in (0, 1)')
        if not self.ramp_s > 0:
            raise ValueError(f'ramp_s {self.ramp_s} must be > 0')
        if not 0 < self.min_rate_fraction <= 1:
            raise ValueError(f'min_rate_fraction {self.min_rate_fraction} must be in (0, 1]')
        if not (self.slowdown_rtts > 0 and self.slowdown_max_rtt_s > 0):
            raise ValueError(f'slowdown_rtts {self.slowdown_rtts} and slowdown_max_rtt_s '
                             f'{self.slowdown_max_rtt_s} must be > 0')
        if not self.slowdown_spacing >= 1:
            raise ValueError(f'slowdown_spacing {self.slowdown_spacing} must be >= 1')
        if not 0 < self.slowdown_fraction < 1:
            raise ValueError(f'slowdown_fraction {self.slowdown_fraction} must be in (0, 1)')
        if not self.delay_filter_samples >= 1:
            raise ValueError(f'delay_filter_samples {self.delay_filter_samples} must be >= 1')
        if not 0 < self.validated_fraction <= 1:
            raise ValueError(f'validated_fraction {self.validated_fraction} must be in (0, 1]')
        if not self.validation_window_s > 0:
            raise ValueError(f'validation_window_s {self.validation_window_s} must be > 0')
        if not self.probe_spacing_max_s > 0:
            raise ValueError(f'probe_spacing_max_s {self.probe_spacing_max_s} must be > 0')
        if not self.initial_min_bytes_per_s >= 0:
            raise ValueError(f'initial_min_bytes_per_s {self.initial_min_bytes_per_s} '
                             'must be >= 0')
        if not 1 < self.startup_growth <= 4:
            raise ValueError(f'startup_growth {self.startup_growth} must be in (1, 4]')
        if not self.undo_samples >= 0:
            raise ValueError(f'undo_samples {self.undo_samples} must be >= 0')
        if not 0 < self.probe_delivery_fraction <= 1:
            raise ValueError(f'probe_delivery_fraction {self.probe_delivery_fraction} '
                             'must be in (0, 1]')


class WindowedMin:
    """Smallest value seen in the last one to two windows (two-bucket running minimum)."""

    __slots__ = ('window_s', 'current', 'previous', 'started')

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self.current = math.inf
        self.previous = math.inf
        self.started = -math.inf

    def add(self, value: float, now: float) -> None:
        """Take one value."""
        if now - self.started >= self.window_s:
            self.previous = self.current if now - self.started < 2 * self.window_s \
                else math.inf
            self.current = math.inf
            self.started = now
        if value < self.current:
            self.current = value

    @property
    def value(self) -> float:
        """Return the minimum (inf before any value)."""
        return min(self.current, self.previous)


class PathRate:
    """The rate one peer link may send at, from its round trips and delivery rate."""

    def __init__(self, *, budget_bytes_per_s: float, now: float,
                 config: PathRateConfig = PathRateConfig()) -> None:
        if not budget_bytes_per_s > 0:
            raise ValueError(f'budget {budget_bytes_per_s} must be > 0')
        self.config = config
        self.budget = budget_bytes_per_s
        self.reserved = 0.0
        # Start-up: from a fraction of the budget, growing per interval until the first sign
        # of a queue (several robots healed at once must not all open at their budget).
        self.startup = True
        # At least initial_min_bytes_per_s (a budget at a robot's share, 61 kB/s, started at
        # 3.8 kB/s: one datagram every 0.3 s, and each step of the start-up waits for an ACK).
        self.rate = min(budget_bytes_per_s, max(self.min_rate,
                                                budget_bytes_per_s * config.initial_fraction,
                                                config.initial_min_bytes_per_s))
        self.min_rtt = WindowedMin(config.min_rtt_window_s)
        self._above = 0
        self.delivery_rate = 0.0
        self.queue_delay_s = 0.0
        self.decreases = 0
        self.overloads = 0
        self.increases = 0
        self.slowdowns = 0
        self._interval_start = now
        self._interval_rtt = math.inf
        self._interval_delivery = 0.0
        self._interval_deliveries = 0
        self._interval_at_rate = 0
        self._interval_backlogged = False
        self._interval_drained = False
        self._hold_until = -math.inf
        # A slowdown: until when, the rate to resume at, and when the next may start.
        self._slow_until = -math.inf
        self._resume_rate = 0.0
        self._slow_started = -math.inf
        self._next_slowdown = -math.inf
        self._queue_seen = False
        # Whether the running slowdown followed a queue, the minimum round trip before it,
        # the delivery rate it started from, and how far apart slowdowns that found nothing
        # are (doubling, up to probe_spacing_max_s).
        self._slow_warranted = False
        self._min_before_slow = math.inf
        self._delivery_before_slow = 0.0
        self._probe_backoff = 1.0
        self._probe_at = math.inf
        # The path delivered under probe_delivery_fraction of the rate since the last slowdown
        # (random loss that heavy, or a queue of ours that the delay signal does not show).
        self._short_seen = False
        self._short = 0
        # Under `overload_ratio` of the rate (whatever the loss) in two intervals since the
        # last slowdown: probed sooner, after `_early_mult` times the last slowdown's length
        # (doubling while such probes find nothing, back to 1 when one finds the minimum).
        self._severe_seen = False
        self._severe = 0
        self._early_mult = 1.0
        self._early_at = -math.inf
        self._sent_at_rate = False
        # An overload cut taken on one interval's evidence: the rate before it, and how many
        # more delivery samples may still show it was noise and undo it.
        self._undo_rate = 0.0
        self._undo_left = 0
        self.undos = 0
        # The last few round-trip samples (the current delay is their minimum, as LEDBAT's
        # filter: one late ACK from a busy host is not a queue), and (time, wire bytes sent)
        # marks of the last validation window (how much of the rate the link used).
        self._recent_rtts: deque[float] = deque(maxlen=config.delay_filter_samples)
        self._recent_deliveries: deque[float] = deque(maxlen=config.delay_filter_samples)
        self._sent_marks: deque[tuple[float, float]] = deque()
        # The link's wire bytes sent as of the last ACK, and as of this interval's start.
        self._sent_bytes: float | None = None
        self._interval_sent_from: float | None = None
        self._interval_sent_at = now

    @property
    def sustained_rate(self) -> float:
        """Return the rate the link sends at but for a slowdown (what a feeder paces to)."""
        if self.slowed:
            return max(self.send_rate, min(self.budget, self._resume_rate))
        return self.send_rate

    def _used_fraction(self, now: float, sent_bytes: float | None) -> float | None:
        # The share of the rate the link used over the last validation window (None unknown).
        if sent_bytes is None:
            return None
        marks = self._sent_marks
        marks.append((now, sent_bytes))
        window = self.config.validation_window_s
        while len(marks) > 2 and now - marks[1][0] >= window:
            marks.popleft()
        then, sent_then = marks[0]
        if now - then < window / 2:
            return None  # too short to tell
        return (sent_bytes - sent_then) / (now - then) / self.send_rate

    @property
    def slowed(self) -> bool:
        """Return True while a slowdown holds the rate down (the queue we hold drains)."""
        return math.isfinite(self._slow_until)

    @property
    def min_rate(self) -> float:
        """Return the floor: the reservation plus a probe's worth (keeps samples coming)."""
        return min(self.budget, self.reserved + max(self.config.min_rate_bytes_per_s,
                                                    self.budget * self.config.min_rate_fraction))

    def set_reserved(self, reserved_bytes_per_s: float) -> None:
        """Set the rate taken by unacknowledged traffic (time-sensitive frames) first."""
        if not reserved_bytes_per_s >= 0:
            raise ValueError(f'reserved rate {reserved_bytes_per_s} must be >= 0')
        self.reserved = reserved_bytes_per_s
        self.rate = max(self.rate, self.min_rate)

    @property
    def send_rate(self) -> float:
        """Return the rate the link sends at now (never above the budget)."""
        return min(self.rate, self.budget)

    def set_budget(self, budget_bytes_per_s: float) -> None:
        """Change the configured budget (the estimate keeps, capped by it)."""
        if not budget_bytes_per_s > 0:
            raise ValueError(f'budget {budget_bytes_per_s} must be > 0')
        self.budget = budget_bytes_per_s
        self.rate = min(max(self.rate, self.min_rate), budget_bytes_per_s)
        self._resume_rate = min(self._resume_rate, budget_bytes_per_s)

    def restart(self, now: float) -> None:
        """Start a fresh interval (the link came back: nothing measured before counts)."""
        self._interval_start = now
        self._interval_rtt = math.inf
        self._interval_delivery = 0.0
        self._interval_deliveries = 0
        self._interval_at_rate = 0
        self._interval_backlogged = False
        self._interval_drained = False
        self._above = 0
        self._hold_until = -math.inf
        self._undo_left = 0
        self._recent_deliveries.clear()
        if self.slowed:
            self._end_slowdown(now)

    def on_ack(self, now: float, *, rtt_s: float | None, delivery_rate: float | None,
               srtt_s: float | None, backlogged: bool, sent_bytes: float | None = None,
               loss: float = 0.0, app_limited: bool = False) -> bool:
        """
        Take what one ACK measured; return True when the rate changed.

        `rtt_s` is a valid (Karn) round trip or None; `delivery_rate` a delivery-rate sample
        in wire bytes/s or None; `srtt_s` the smoothed round trip (sets the interval);
        `backlogged` whether data was waiting for the rate; `sent_bytes` the wire bytes the
        link has sent since it started (any counter that only grows): the rate may grow while
        data waits or while the link uses at least `validated_fraction` of it (a feeder that
        paces to the rate, as the Data Reporter does, never lets data wait, as TCP's
        congestion-window validation counts a window half used as used). `loss` is the
        link's measured loss (0..1): a path is overloaded when it delivers under
        `overload_ratio` of what survives it (at 4 dB a radio does lose half of what is sent).
        `app_limited`: the sample's datagram left while the link had less to send than its
        rate allowed, so the sample is a floor of what the path carries, never a shortfall
        (a steady stream at half the link, its 8 KB messages queued for a moment each, was
        cut 13-21 times in 30 s on such samples, to 14-17 kB/s).
        """
        cfg = self.config
        if rtt_s is not None and rtt_s >= 0:
            self.min_rtt.add(rtt_s, now)
            self._recent_rtts.append(rtt_s)
            if rtt_s < self._interval_rtt:
                self._interval_rtt = rtt_s
        used = self._used_fraction(now, sent_bytes)
        if sent_bytes is not None:
            self._sent_bytes = sent_bytes
            if self._interval_sent_from is None:
                self._interval_sent_from, self._interval_sent_at = sent_bytes, now
        # What the path delivered says what it carries only while the link sent at its rate
        # (data waited and the link used it: a feeder's pace is no shortfall of the path).
        self._sent_at_rate = self._interval_backlogged or backlogged
        if used is not None and used < cfg.probe_delivery_fraction:
            self._sent_at_rate = False
        if delivery_rate is not None:
            self._recent_deliveries.append(delivery_rate)
            self._interval_deliveries += 1
            self._interval_at_rate += not app_limited
            if delivery_rate > self._interval_delivery:
                self._interval_delivery = delivery_rate
        self._interval_backlogged = self._interval_backlogged or backlogged
        self._interval_drained = self._interval_drained or not backlogged
        if self._undo_left and delivery_rate is not None:
            self._undo_left -= 1
            if delivery_rate >= self._undo_rate * (1.0 - min(max(loss, 0.0), 0.9)) * \
                    cfg.overload_ratio:
                # The path carried the old rate after all: one interval's low samples were
                # ACKs bunched on a slow link, not an overload.
                self._undo_left = 0
                self.undos += 1
                if self.slowed:
                    self._resume_rate = max(self._resume_rate, min(self.budget, self._undo_rate))
                    return False
                self.rate = max(self.min_rate, min(self.budget, self._undo_rate))
                return True
        # About one round trip of the empty path (with the target's queue): a sender decides
        # as often on a long queue as on a short one, and the queue drains sooner.
        base_rtt = self.min_rtt.value
        interval = max(cfg.min_interval_s, base_rtt + cfg.target_delay_s
                       if math.isfinite(base_rtt) else (srtt_s or 0.0))
        elapsed = now - self._interval_start
        if elapsed < interval:
            return False
        changed = False
        if 0 < self._interval_deliveries < cfg.delay_filter_samples:
            # The interval's largest delivery sample, or the last few samples' when it had
            # fewer (one ACK's sample on a slow link swings from a third to three times the
            # rate: two low ones in a row cut a link at its budget to the floor).
            self._interval_delivery = max(self._recent_deliveries)
        if self._interval_delivery > 0:
            self.delivery_rate = self._interval_delivery
        if math.isfinite(self._interval_rtt):
            # The interval's smallest round trip, or the last few samples' when the interval
            # had fewer (a slow link's interval holds one ACK: one busy moment of either host
            # would read as a queue).
            current = min(self._interval_rtt, min(self._recent_rtts))
            self.queue_delay_s = max(0.0, current - self.min_rtt.value)
        if self.slowed:
            if now >= self._slow_until:
                self._end_slowdown(now)
                changed = True
            self._next_interval(now)
            return changed
        # The path delivered far less than we sent at: no random radio loss takes that much
        # (a queue that was full before the first sample hides from the delay signal).
        survives = 1.0 - min(max(loss, 0.0), 0.9)
        # Sent at the rate: data waited at every ACK of the interval and a sample is not
        # app-limited (a stream at half the link, each 8 KB message queued for a moment,
        # has samples from a third to 1.3 x of what it offers).
        at_rate = not self._interval_drained and self._interval_at_rate > 0
        # The share of the rate the path delivered while the link sent at it (1: none short).
        share = self._interval_delivery / self.send_rate \
            if self._sent_at_rate and at_rate and self._interval_delivery > 0 else 1.0
        self._short = self._short + 1 if share < cfg.probe_delivery_fraction else 0
        self._severe = self._severe + 1 if share < cfg.overload_ratio else 0
        self._short_seen = self._short_seen or self._short >= cfg.confirm_intervals
        self._severe_seen = self._severe_seen or self._severe >= cfg.confirm_intervals
        # An overload: sent at the rate, the path delivered under half of what survives of
        # what the link sent (not of the rate it was allowed).
        overloaded = at_rate and 0 < self._interval_delivery < \
            self._interval_sent_rate(now) * survives * cfg.overload_ratio
        # Decide also without a round-trip sample (every datagram of the interval was a
        # retransmission): a path that delivers what we send may take more.
        if (math.isfinite(self._interval_rtt) or self._interval_delivery > 0) and \
                now >= self._hold_until:
            if self.startup and math.isfinite(self._interval_rtt) and \
                    self.queue_delay_s > cfg.target_delay_s / 2:
                self.startup = False
                # The first slowdown once the queue the start-up built is measured.
                self._next_slowdown = self._probe_at = now + cfg.slowdown_rtts * interval
                self._queue_seen = True
            queued = math.isfinite(self._interval_rtt) and \
                self.queue_delay_s > cfg.target_delay_s
            self._above = self._above + 1 if queued or overloaded else 0
            confirmed = self._above >= cfg.confirm_intervals
            # An overload acts at once: robots healed at once overfill a shared port's queue
            # within the round trip a confirmation waits (its tail drops were most of their
            # retransmissions); the next delivery samples undo a cut that was noise.
            if confirmed or overloaded:
                keep = 1.0 - cfg.decrease
                if overloaded:
                    # Evidence, not noise: what the path delivered, whatever it did before
                    # (a delivery peak from an ACK burst must not hold the rate up).
                    rate = self._interval_delivery * keep
                else:
                    # Proportional to the rate, with no floor from the past: a floor at what
                    # the path once delivered would keep a sender that was ahead ahead.
                    rate = self.send_rate * keep
                before = self.send_rate
                self.rate = max(self.min_rate, min(self.send_rate, rate))
                self._undo_rate = before
                self._undo_left = 0 if confirmed else cfg.undo_samples
                self._above = 0
                self.decreases += 1
                self.overloads += overloaded
                if self.startup:
                    self._probe_at = now + cfg.slowdown_rtts * interval
                self.startup = False
                self._hold_until = now + max(interval, srtt_s or 0.0)
                self._queue_seen = True
                changed = True
            elif not queued and (self._interval_backlogged or
                                 (used or 0.0) >= cfg.validated_fraction) \
                    and self.rate < self.budget:
                step = self.budget * min(elapsed, 4 * interval) / cfg.ramp_s
                if self.startup:
                    # Growing by `startup_growth` per round trip (with its queue): the samples
                    # that say the queue grew come one round trip after the rate that grew it.
                    # Not doubling: four robots healed at once, each doubling, sent four times
                    # the shared port's rate into it before any sample showed its queue (a
                    # switch's burst allowance hides the first 130 ms of it).
                    rtt = max(interval, srtt_s or 0.0, self._interval_rtt
                              if math.isfinite(self._interval_rtt) else 0.0)
                    step = max(step, (cfg.startup_growth - 1) * self.send_rate
                               * min(1.0, elapsed / rtt))
                self.rate = min(self.budget, self.send_rate + step)
                self.increases += 1
                changed = True
                if self.startup and self.rate >= self.budget:
                    # At the budget with no queue seen: the first probe comes soon (a queue
                    # full before the first sample hides from the delay signal).
                    self.startup = False
                    self._probe_at = now + cfg.slowdown_rtts * interval
            due = now >= self._next_slowdown if self._queue_seen else \
                self._short_seen and now >= self._probe_at
            if not self.startup and (due or self._severe_seen and now >= self._early_at):
                self._start_slowdown(now, min(cfg.slowdown_max_rtt_s,
                                              max(interval, srtt_s or 0.0)))
                changed = True
        self._next_interval(now)
        return changed

    def _interval_sent_rate(self, now: float) -> float:
        # What the link sent at over this interval (at most its rate): a stream at half the
        # link never sends at the rate, so falling short of the rate is no overload.
        elapsed = now - self._interval_sent_at
        if self._sent_bytes is None or self._interval_sent_from is None or elapsed <= 0:
            return self.send_rate
        return min(self.send_rate, (self._sent_bytes - self._interval_sent_from) / elapsed)

    def _start_slowdown(self, now: float, rtt: float) -> None:
        self._resume_rate = self.send_rate
        # A sender whose path delivered under `overload_ratio` of its rate while data waited
        # (its minimum round trip measured behind the queue it keeps full, at 8x its share)
        # slows to a fraction of what was delivered: a quarter of its rate still overfills.
        delivered = self.delivery_rate
        if not (self._sent_at_rate and 0 < delivered < self.send_rate):
            delivered = self.send_rate
        self._delivery_before_slow = delivered
        self.rate = max(self.min_rate, delivered * self.config.slowdown_fraction)
        self._slow_started = now
        self._slow_until = now + self.config.slowdown_rtts * rtt
        self._slow_warranted = self._queue_seen
        self._min_before_slow = self.min_rtt.value
        self._queue_seen = self._short_seen = self._severe_seen = False
        self.slowdowns += 1

    def _end_slowdown(self, now: float) -> None:
        cfg = self.config
        resume = self._resume_rate
        # The path's minimum came down: the rate was set against a base that held a queue
        # (ours, most likely): resume at what the path delivered, not above it.
        found = self.min_rtt.value < self._min_before_slow - cfg.target_delay_s / 2
        if found:
            resume = min(resume, self._delivery_before_slow)
        self.rate = max(self.min_rate, min(self.budget, resume))
        # A slowdown after a queue, or one that found a lower minimum, comes back at LEDBAT++'s
        # spacing; one that found nothing on a path that showed no queue comes back ever
        # later (a probe, as BBR's ProbeRTT: the minimum of a path is only ever learnt when
        # its queue is empty).
        self._probe_backoff = 1.0 if self._slow_warranted or found else \
            min(self._probe_backoff * 2, 1024.0)
        gap = cfg.slowdown_spacing * (now - self._slow_started)
        self._next_slowdown = now + gap
        self._probe_at = now + min(gap * self._probe_backoff, max(gap, cfg.probe_spacing_max_s))
        # A path that delivered under half of what it was sent (a queue of its own that the
        # delay signal cannot show: its minimum was taken behind it, and its tail drop reads
        # as loss) is probed again sooner: at LEDBAT++'s spacing a robot held its budget,
        # 10-24 x its share, for 5-6 s after traffic that kept the queue full had stopped.
        self._early_mult = 1.0 if found else min(self._early_mult * 2, 1024.0)
        self._early_at = now + self._early_mult * (now - self._slow_started)
        self._slow_until = -math.inf
        # For one round trip the delivery samples still hold the slowdown.
        self._above = 0
        self._hold_until = now + (now - self._slow_started) / self.config.slowdown_rtts

    def _next_interval(self, now: float) -> None:
        self._interval_start = now
        self._interval_sent_from, self._interval_sent_at = self._sent_bytes, now
        self._interval_rtt = math.inf
        self._interval_delivery = 0.0
        self._interval_deliveries = 0
        self._interval_at_rate = 0
        self._interval_backlogged = False
        self._interval_drained = False
