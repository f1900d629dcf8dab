"""
All protocol state towards one peer, and the figures link_status reports about it.

The engine decides what happens; a `PeerLink` is where it is kept: ARQ sender and receiver,
liveness, the link's token bucket and scheduler, per-topic queues of `OutMessage`s, the
reassembler, session flags and the smoothed goodput and loss; for time-sensitive topics a
latest-wins slot per key, a bucket per topic and the replay window of their frames.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import NamedTuple
import zlib

from achord_mm_bridge.arq import ArqReceiver, ArqSender, Liveness, RtoEstimator
from achord_mm_bridge.auth import SlidingWindow
from achord_mm_bridge.engine_config import EngineConfig
from achord_mm_bridge.latest_slot import LatestSlots
from achord_mm_bridge.names import NameDecoder, NameEncoder, Names
from achord_mm_bridge.path_rate import PathRate
from achord_mm_bridge.pmtu import PathMtu
from achord_mm_bridge.peers import Peer
from achord_mm_bridge.reassembly import Reassembler
from achord_mm_bridge.token_bucket import LinkScheduler, TokenBucket

# The receiver accepts sequence numbers this far ahead of its cumulative point; a sender's
# window must not exceed it.
MAX_WINDOW = 65536
CONTROL_SPAN = 1024
# Time-sensitive frames are never resent, so a hole never blocks; 4096 covers any reordering.
TIME_SENSITIVE_SPAN = 4096


def topic_id_of(topic: str) -> int:
    """Return the 16-bit wire id of a topic name (informational at the receiver)."""
    return zlib.crc32(topic.encode('utf-8')) & 0xFFFF


@dataclass(frozen=True)
class LinkStats:
    """One peer link as link_status reports it."""

    peer: str
    connected: bool
    rtt_s: float
    loss: float
    goodput_bytes_per_s: float
    queued_bytes: int
    send_rate_bytes_per_s: float
    tokens_bytes: float
    last_heard_age_s: float
    inflight_datagrams: int
    sent_datagrams: int = 0
    retransmitted: int = 0
    timeouts: int = 0
    paused: bool = False
    budget_bytes_per_s: float = math.nan
    path_rate_bytes_per_s: float = math.nan
    delivery_rate_bytes_per_s: float = math.nan
    min_rtt_s: float = math.nan
    queue_delay_s: float = math.nan
    retx_per_new: float = 0.0
    spurious_retransmissions: int = 0
    rto_backoffs: int = 0
    rate_decreases: int = 0
    # Bytes this peer acknowledged hop by hop since the start (progress, per peer).
    acked_bytes: int = 0
    # The largest datagram sent to this peer now (path MTU discovery, pmtu.py) and its state.
    datagram_bytes: int = 0
    pmtu_state: str = ''


class LinkView(NamedTuple):
    """What the reporter acts on, per peer: reachable, and the rate it may pace to."""

    connected: bool
    rate_bytes_per_s: float


class OutMessage:
    """
    A message being sent: its bytes, how much of it is sent, what is unacknowledged.

    `flags` are its segment flags (framing.segment_flags: codec, channel); `next_offset` the
    first byte not yet put in a datagram; `unacked` how many datagrams in flight carry a
    piece of it; `sent_all` whether its last piece went (it is acknowledged when both say so).
    What it sends is its name header (names.py) and `body`; `defines` is the dictionary
    index its header defines (None: it defines none).
    """

    __slots__ = ('topic', 'topic_id', 'flags', 'names', 'body', 'defines', 'data', 'view',
                 'size', 'msg_id', 'next_offset', 'unacked', 'sent_all')

    def __init__(self, topic: str, flags: int, body: bytes, names: Names = (),
                 encoder: NameEncoder | None = None) -> None:
        self.topic = topic
        self.topic_id = topic_id_of(topic)
        self.flags = flags
        self.names = names
        self.body = body
        self.msg_id = -1
        self.encode(encoder or NameEncoder(0))
        self.restart()

    @property
    def short(self) -> bool:
        """Return whether it names its names by index (names.py short form)."""
        return bool(self.names) and bool(self.data[0] & 1)

    def encode(self, encoder: NameEncoder) -> None:
        """(Re)build the bytes it sends with the link's dictionary as it is now."""
        header, self.defines = encoder.header(self.names)
        self.data = header + self.body
        self.view = memoryview(self.data)
        self.size = len(self.data)
        # The body is kept as a view of what it sends, not a second copy (a 50 MB map).
        self.body = self.view[len(header):]

    def restart(self) -> None:
        """Send it again from its first byte (its receiver lost everything)."""
        self.next_offset = 0
        self.unacked = 0
        self.sent_all = False


class PeerLink:
    """All protocol state towards one peer."""

    def __init__(self, peer: Peer, addr: tuple, config: 'EngineConfig', now: float) -> None:
        self.peer = peer
        self.addr = addr
        self.config = config
        rate = peer.rate_bytes_per_s
        burst = max(config.min_burst_bytes, rate * config.link_burst_s)
        self.link_bucket = TokenBucket(rate, burst, now)
        self.scheduler = LinkScheduler(self.link_bucket, config.allocations,
                                       work_conserving=config.work_conserving,
                                       priorities=config.priorities)
        # What the path carries (None: send at the budget, as configured).
        self.path: PathRate | None = PathRate(
            budget_bytes_per_s=rate, now=now, config=config.path_rate) \
            if config.path_rate_control else None
        # Time-sensitive: one slot per key, a bucket per topic that never borrows (its share
        # is bounded) and is charged to the link too; frames have their own seq counter.
        self.ts_slots = LatestSlots()
        self.ts_buckets = {name: TokenBucket(t.rate_bytes_per_s, t.burst_bytes, now)
                           for name, t in config.time_sensitive.items()}
        self.ts_seq = 0
        self.apply_rate()
        self.sender = ArqSender(window=config.window, rto=RtoEstimator(
            initial_s=config.rto_initial_s, min_s=config.rto_min_s, max_s=config.rto_max_s),
            max_ack_delay_s=config.ack_delay_s)
        self.liveness = Liveness(dead_after_s=config.dead_after_s,
                                 keepalive_s=config.keepalive_s,
                                 unreachable_probe_s=config.unreachable_probe_s)
        self.queues: dict[str, deque[OutMessage]] = {}
        self.backlog: dict[str, int] = {}
        self.queued_bytes = 0
        self.next_msg_id = 1
        # The name dictionary of this session towards the peer (its receiving half is in
        # reset_receive): reset with every new peer epoch.
        self.names_out = NameEncoder()
        self.ctrl_seq = 0
        self.resync = False
        self.want_probe = False
        # Probes sent since the peer's last ACK, and when the first of them went: with one
        # outstanding, its ACK gives the round trip before any data does (seed_rtt).
        self.probes_unanswered = 0
        self.probe_sent_at = -math.inf
        # Why sending is paused ('' = it is not): 'send_error' or 'silence' (engine._pause).
        self.paused = ''
        # True once the peer acknowledged a session for our stream (a probe echoing its
        # epoch reached it); DATA waits for that so it is never sent into the void.
        self.session_ok = False
        self.peer_epoch: int | None = None
        # Path MTU discovery (the engine enables it when the socket sets DF); pieces of
        # in-flight datagrams that a smaller size cut off wait in `leftover` as
        # (message, offset, length) for new datagrams; `pmtu_reply` the (id, size) of the
        # peer's last probe, to acknowledge.
        self.pmtu = PathMtu(config.datagram_bytes, config.largest_datagram_bytes)
        self.leftover: deque[tuple[OutMessage, int, int]] = deque()
        self.pmtu_reply: tuple[int, int] | None = None
        self.reset_receive()
        self.acked_bytes = 0
        self._stats_at = now
        self._stats_acked = 0
        self._stats_sent = 0
        self._stats_retx = 0
        self.goodput = 0.0
        self.loss = 0.0
        self.retx_per_new = 0.0
        # Retransmissions an outage caused are not radio loss, and the loss estimate sets the
        # rate the Data Reporter paces to: the resync after a reconnect (`outage_retx`, added
        # by the engine) is left out, and when the peer is found unreachable the estimate
        # goes back to what it was when the peer was last heard (`_loss_log`).
        self.outage_retx = 0
        self._loss_log: deque[tuple[float, float]] = deque(maxlen=64)
        self._was_connected = False

    def probe_sent(self, now: float) -> None:
        """Record a probe (keepalive or session probe) sent to the peer."""
        if not self.probes_unanswered:
            self.probe_sent_at = now
        self.probes_unanswered += 1

    def probe_answered(self, now: float) -> float | None:
        """
        Take the peer's ACK as the answer to our probes; return the RTT it gave, if any.

        Only a sole outstanding probe times the round trip exactly (which of several an ACK
        answers is unknown), and only while no data has: the handshake's sample spares the
        first data datagram the initial RTO (1 s, RFC 6298) when it is lost, as TCP's SYN
        and QUIC's handshake samples do.
        """
        sole = self.probes_unanswered == 1
        self.probes_unanswered = 0
        if not sole or self.sender.rto.srtt is not None:
            return None
        rtt = max(0.0, now - self.probe_sent_at)
        self.sender.rto.sample(rtt)
        return rtt

    def reset_receive(self) -> None:
        """Forget everything received (the peer started a new epoch)."""
        cfg = self.config
        self.receiver = ArqReceiver(span=MAX_WINDOW, ack_every=cfg.ack_every,
                                    ack_delay_s=cfg.ack_delay_s)
        self.control_window = SlidingWindow(CONTROL_SPAN)
        self.ts_window = SlidingWindow(TIME_SENSITIVE_SPAN)
        self.names_in = NameDecoder()
        # ACKs still to carry the names-lost flag (a short-form name could not be resolved).
        self.names_lost_acks = 0
        self.reassembler = Reassembler(timeout_s=cfg.reassembly_timeout_s,
                                       max_partial_bytes=cfg.max_partial_bytes,
                                       max_message_bytes=cfg.max_message_bytes)

    @property
    def budget(self) -> float:
        """Return the configured link budget, wire bytes per second."""
        return self.peer.rate_bytes_per_s

    def set_rate(self, rate: float) -> None:
        """Change the link budget."""
        if self.path is not None:
            self.path.set_budget(rate)
        self.apply_rate()

    def set_topic_rates(self, config: 'EngineConfig', now: float) -> None:
        """Take a config whose topic allocations or time-sensitive shares changed."""
        self.config = config
        self.scheduler.set_allocations(config.allocations, now)
        for name, topic in config.time_sensitive.items():
            bucket = self.ts_buckets.get(name)
            if bucket is None:
                self.ts_buckets[name] = TokenBucket(topic.rate_bytes_per_s, topic.burst_bytes,
                                                    now)
            else:
                bucket.refill(now)
                bucket.set_rate(topic.rate_bytes_per_s, topic.burst_bytes)
        self.apply_rate()

    def apply_rate(self) -> None:
        """Send at what the path allows within the budget; topic shares scale with it."""
        budget = self.budget
        if self.path is not None:
            self.path.set_reserved(self.ts_reserved_bytes_per_s)
        rate = budget if self.path is None else self.path.send_rate
        burst = max(self._burst_floor, rate * self.config.link_burst_s)
        self.link_bucket.set_rate(rate, burst)
        self.scheduler.scale(rate / budget)
        # Time-sensitive buckets keep their configured rate: the path estimate learns from
        # acknowledged (reliable) data only, and each frame needs link tokens too, so a slow
        # path still limits them.

    @property
    def _burst_floor(self) -> float:
        # A configured budget keeps its 16 KiB of burst; a rate learnt from the path is paced
        # (two of the largest datagrams): robots healed at once, each sending 16 KiB into a
        # shared port at once, overflow its queue before the first ACK says anything.
        if self.path is None:
            return self.config.min_burst_bytes
        return 2 * self.config.largest_datagram_bytes

    @property
    def has_unsent(self) -> bool:
        """Return whether message bytes wait to be sent (queued, or cut off by a smaller MTU)."""
        return bool(self.leftover) or any(self.backlog.values())

    @property
    def ts_reserved_bytes_per_s(self) -> float:
        """Return the link rate reserved for time-sensitive topics (their buckets' rates)."""
        return sum(bucket.rate for bucket in self.ts_buckets.values())

    def on_ack_measured(self, now: float) -> None:
        """Feed what the last ACK measured to the path estimate (engine, after on_ack)."""
        path = self.path
        if path is None:
            return
        sender = self.sender
        backlogged = bool(sender.retx) or any(size > 0 for size in self.backlog.values())
        if path.on_ack(now, rtt_s=sender.rtt_sample, delivery_rate=sender.rate_sample,
                       app_limited=sender.rate_sample_app_limited,
                       srtt_s=sender.rto.srtt, backlogged=backlogged,
                       sent_bytes=self.link_bucket.charged, loss=self.loss):
            self.apply_rate()

    def stats(self, now: float, efficiency: float, *, smooth: bool = True) -> LinkStats:
        """
        Return this link's figures, updating the smoothed goodput and loss.

        `smooth` False leaves the averages alone: their weights are per report, so a report
        sent early (status_trigger.py) must not count as one.
        """
        sender = self.sender
        elapsed = now - self._stats_at
        if smooth and elapsed > 0.05:
            acked = self.acked_bytes - self._stats_acked
            sent = sender.sent_datagrams - self._stats_sent
            retx = sender.retransmitted - self._stats_retx
            excused = min(retx, self.outage_retx)
            self.outage_retx -= excused
            retx -= excused
            self.goodput = 0.5 * self.goodput + 0.5 * acked / elapsed
            if sent + retx and self.liveness.connected:
                self.loss = 0.7 * self.loss + 0.3 * retx / (sent + retx)
                self._loss_log.append((now, self.loss))
                if sent:
                    self.retx_per_new = 0.7 * self.retx_per_new + 0.3 * retx / sent
            self._stats_at = now
            self._stats_acked = self.acked_bytes
            self._stats_sent = sender.sent_datagrams
            self._stats_retx = sender.retransmitted
        path = self.path
        connected = self._note_connected()
        rate = self._send_rate(connected, efficiency)
        srtt = sender.rto.srtt
        min_rtt = sender.rto.min_rtt if path is None else path.min_rtt.value
        return LinkStats(
            peer=self.peer.robot_id, connected=connected,
            rtt_s=srtt if srtt is not None else math.nan, loss=self.loss,
            goodput_bytes_per_s=self.goodput, queued_bytes=max(0, self.queued_bytes),
            send_rate_bytes_per_s=rate, tokens_bytes=self.link_bucket.refill(now),
            last_heard_age_s=now - self.liveness.last_heard,
            inflight_datagrams=len(sender.inflight), sent_datagrams=sender.sent_datagrams,
            retransmitted=sender.retransmitted, timeouts=sender.timeouts,
            paused=bool(self.paused), budget_bytes_per_s=self.budget,
            acked_bytes=self.acked_bytes,
            path_rate_bytes_per_s=self.link_bucket.rate,
            delivery_rate_bytes_per_s=path.delivery_rate if path is not None else math.nan,
            min_rtt_s=min_rtt if math.isfinite(min_rtt) else math.nan,
            queue_delay_s=path.queue_delay_s if path is not None else math.nan,
            retx_per_new=self.retx_per_new, spurious_retransmissions=sender.spurious,
            rto_backoffs=sender.backoffs,
            rate_decreases=path.decreases if path is not None else 0)

    def view(self, efficiency: float) -> LinkView:
        """
        Return only what status_trigger compares: `stats` without building every figure.

        For the early look between reports (every status_min_interval_s); like
        `stats(smooth=False)` it leaves the averages alone.
        """
        connected = self._note_connected()
        return LinkView(connected, self._send_rate(connected, efficiency))

    def _note_connected(self) -> bool:
        """Return whether the peer is reachable; when it went down, set loss as before it."""
        connected = self.liveness.connected
        if self._was_connected and not connected:
            # Timeouts into the silence before the peer was declared unreachable.
            before = [loss for t, loss in self._loss_log if t <= self.liveness.last_heard]
            if before:
                self.loss = before[-1]
        self._was_connected = connected
        return connected

    def _send_rate(self, connected: bool, efficiency: float) -> float:
        """Return the message bytes/s the Data Reporter may pace to (0 unless sending)."""
        if not connected or self.paused:
            return 0.0
        # What the Data Reporter may pace to: the link less the time-sensitive reservation;
        # during a slowdown (two round trips that drain the path's queue) the rate it resumes
        # at: this queue holds the difference, and a 1 Hz report taken in one would hold the
        # reporter at a quarter of the rate for a second.
        path = self.path
        link_rate = self.link_bucket.rate if path is None else max(
            self.link_bucket.rate, path.sustained_rate)
        reliable = max(0.0, link_rate - self.ts_reserved_bytes_per_s)
        return reliable * efficiency * (1.0 - self.loss)
