"""
The Data Reporter core: local messages in, Envelopes and Acks out, deliveries back.

Crash semantics (the store commits every tick, in `tick`):
- sender: a message gets its sequence number and is queued in memory, then committed with
  the new next-seq; only committed messages are sent. A message taken from DDS but not yet
  committed when the process dies comes back from the transient-local publisher when the
  reporter restarts, and the replay filter drops the ones that were committed.
- receiver: the received set (and held key data) is committed before the delivery is
  published and before it is acknowledged. An unacknowledged message is resent by its source
  and deduplicated here. The local publish cannot be part of the commit, so each delivery is
  committed as pending with the state that accepts it and cleared by a second commit right
  after the publish (`mark_published`): a kill between the two republishes it at restart
  (at least once locally), never loses it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Callable, Iterable

from achord_common.counters import Counters, LogOnce
from achord_common.data_classes import DataClass
from achord_common.payload_codec import CodecError, compress, decompress
from achord_common.team_key import TeamKeys
from achord_data_reporter.ack_batcher import AckBatcher
from achord_data_reporter.ack_ranges import encode_ranges, SeqRangeSet
from achord_data_reporter.buffer_metrics import DrainRateMeter, eta_s
from achord_data_reporter.config import ReporterConfig, ROBOT_ID, SHARED_TOPIC, TopicConfig
from achord_data_reporter.envelope_auth import Check, EndToEndAuth
from achord_data_reporter.local_replay_filter import Identity, LocalReplayFilter
from achord_data_reporter.pacing import LinkPacer
from achord_data_reporter.records import (AckData, BufferStatusData, Delivery, EnvelopeData,
                                          PeerLinkData, TickOutput, TopicBufferData)
from achord_data_reporter.reorder import ReceiveStream, Verdict
from achord_data_reporter.rtt_estimator import RttEstimator
from achord_data_reporter.send_queue import Outgoing, QueueBounds, SendQueue, SkipMarker
from achord_data_reporter.sequencing import SequenceCounter
from achord_data_reporter.store import (MAX_STORED_INT, new_epoch, Store, StoreError,
                                        StoreState)

# Bytes an Envelope adds around its payload on the way (names, numbers, CDR framing).
ENVELOPE_OVERHEAD_BYTES = 96
RELIABLE = (int(DataClass.KEY), int(DataClass.MISSION_CRITICAL))


# Epochs of a source's former stores remembered per stream, to drop their late copies.
RETIRED_EPOCHS = 8


@dataclass
class _Stream:
    """A receive stream with what the store and the ACK need to know about it."""

    source: str
    topic: str
    data_class: int
    type_name: str
    state: ReceiveStream
    epoch: int = 0  # the source store's epoch; 0 until known
    retired: tuple[int, ...] = ()


def _lowest(*limits: int) -> float:
    """Return the lowest of the limits said (0: not said; none said: no limit, inf)."""
    return min((float(limit) for limit in limits if limit), default=math.inf)


class Reporter:
    """Per-topic reliable queues between this robot and its peers."""

    def __init__(self, config: ReporterConfig, store: Store, *, now: float,
                 log: Callable[[str], None] | None = None,
                 log_error: Callable[[str], None] | None = None,
                 auth: EndToEndAuth | None = None) -> None:
        self._started = now
        self.config = config
        # Without one (unit tests, allow_unauthenticated) nothing is tagged or checked.
        self.auth = auth if auth is not None else EndToEndAuth(TeamKeys(None))
        self.robot_id = config.robot_id
        self.store = store
        self.epoch = store.epoch
        self.counters = Counters()
        self._log_once = LogOnce(log or (lambda text: None))
        self._error_once = LogOnce(log_error or log or (lambda text: None))
        self._topics = {t.name: t for t in config.topics}
        self._by_local = {t.local_topic: t for t in config.topics if t.destinations}
        loaded = store.load()
        self._seqs = SequenceCounter(loaded.next_seq)
        self._replays = LocalReplayFilter(config.replay_memory)
        for topic, idents in loaded.seen.items():
            for ident in idents:
                self._replays.remember(topic, ident)
        self._queues: dict[tuple[str, str], SendQueue] = {}
        # Queues holding messages or an unacknowledged skip marker, in insertion order.
        self._busy: dict[tuple[str, str], None] = {}
        self._meters: dict[tuple[str, str], DrainRateMeter] = {}
        self._pacers: dict[str, LinkPacer] = {}
        self._rtt: dict[str, RttEstimator] = {}
        #: Whether the transport's Envelope subscription is matched (the node says, each
        #: tick): an Envelope published before DDS matched it is lost without a word, and
        #: its resend waits a whole timeout (1 s at the start).
        self.transport_matched = True
        # Message-size limits on the path, as learnt: each destination's own (its Acks) and
        # the transport's (link_status); 0 until said.
        self._dest_limits: dict[str, int] = {}
        self._transport_limit = 0
        for topic in config.topics:
            for dest in topic.destinations:
                self._queue(dest, topic)
        self._restore_queues(loaded, now)
        self._streams: dict[tuple[str, str], _Stream] = {}
        for (source, topic), row in loaded.recv.items():
            state = ReceiveStream(ordered=self._ordered(topic, row.data_class),
                                  window=config.reorder_window,
                                  received=SeqRangeSet(row.cumulative, row.ranges),
                                  held=row.held)
            self._streams[(source, topic)] = _Stream(source, topic, row.data_class,
                                                     row.type_name, state, row.epoch,
                                                     row.retired)
        self._acks = AckBatcher(max_delay_s=config.ack_delay_s, every=config.ack_every)
        self._staged_items: list[Outgoing] = []
        self._dirty_streams: set[tuple[str, str]] = set()
        self._touched: dict[tuple[str, str], int] = {}
        # Restored pending deliveries go out first; their rows are already in the store.
        self._deliveries: list[Delivery] = [
            Delivery(source, topic, type_name, data_class, seq, payload, epoch)
            for source, topic, epoch, seq, data_class, type_name, payload in loaded.pending]
        # Received bytes in RAM on their way to the local subscribers: held for order here,
        # delivered and not yet handed out here, and (set by the node after each release)
        # waiting or out unacknowledged there. Bounded by max_local_waiting_bytes.
        self._held_bytes = sum(len(p) for s in self._streams.values()
                               for p in s.state.held.values())
        self._undelivered_bytes = sum(len(d.payload) for d in self._deliveries)
        #: Bytes the node holds for its local subscribers (waiting or unacknowledged).
        self.local_backlog_bytes = 0
        self.counters.inc('redelivered_after_restart', len(self._deliveries))
        # Deliveries handed out and not yet confirmed published (`mark_published`).
        self._handed_out: dict[tuple[str, str, int, int], None] = {}
        self._confirmed: list[tuple[str, str, int, int]] = []

    # -- setup ----------------------------------------------------------------------------

    def _queue(self, dest: str, topic: TopicConfig) -> SendQueue:
        key = (dest, topic.name)
        queue = self._queues.get(key)
        if queue is None:
            bounds = QueueBounds(topic.max_messages, topic.max_bytes, topic.keep_newest)
            queue = SendQueue(dest, topic.name, bounds=bounds,
                              max_in_flight=self.config.max_in_flight)
            self._queues[key] = queue
            self._meters[key] = DrainRateMeter(self.config.rate_window_s)
            self._pacer(dest)
        return queue

    def _pacer(self, dest: str) -> LinkPacer:
        pacer = self._pacers.get(dest)
        if pacer is None:
            c = self.config
            pacer = LinkPacer(default_rate_bytes_per_s=c.default_rate_bytes_per_s,
                              window_s=c.pacing_window_s, min_window_bytes=c.min_window_bytes,
                              now=self._started)
            self._pacers[dest] = pacer
            self._rtt[dest] = RttEstimator(initial_rto_s=c.initial_rto_s, min_rto_s=c.min_rto_s,
                                           max_rto_s=c.max_rto_s)
        return pacer

    def _restore_queues(self, loaded: StoreState, now: float) -> None:
        for (dest, topic), (skip, acked) in loaded.skips.items():
            queue = self._queues.get((dest, topic))
            if queue is not None:
                queue.restore_skip(skip, acked)
                if not acked:
                    self._busy[(dest, topic)] = None
        for dest, topic, seq, codec, raw_size, stamp, payload in loaded.queue:
            config = self._topics.get(topic)
            if config is None or dest not in config.destinations:
                # The deployment no longer sends this topic there: keep the rows, count them.
                self.counters.inc('restored_orphan_messages')
                self._log_once(f'orphan:{dest}:{topic}',
                               f'store holds messages of topic {topic!r} for {dest!r}, which '
                               'this configuration does not send; they stay in the store')
                continue
            queue = self._queue(dest, config)
            shed = queue.push(Outgoing(seq=seq, payload=bytes(payload), raw_size=raw_size,
                                       codec=codec, stamp=stamp, durable=True))
            self.counters.inc('restored_messages')
            self._busy[(dest, topic)] = None
            for gone in shed:
                self.store.stage_dequeue(dest, topic, gone)
            if shed:
                self.store.stage_skip(dest, topic, queue.skip_through, False)

    # -- inputs -----------------------------------------------------------------------------

    def idle(self) -> bool:
        """
        Return whether a tick now would do nothing: nothing queued, staged, held back or due.

        The node stops its commit timer then and restarts it on the next input, so that
        idle topics cost no CPU, however many are configured.
        """
        return not (self._busy or self._deliveries or self._touched or self._dirty_streams
                    or self._confirmed or self._staged_items or self._acks.pending()
                    or self.store.staged())

    def is_local_topic(self, local_topic: str) -> bool:
        """Return whether a local topic is read for sending."""
        return local_topic in self._by_local

    def on_local(self, topic_name: str, raw: bytes, ident: Identity | None, now: float) -> bool:
        """
        Take one serialized message from a local publisher of a shared topic.

        A message above `max_message_bytes` (or above the transport's, once link_status said
        it) is refused here, before it takes a sequence number (ERROR once per topic,
        counted as `local_too_large`): nothing is queued that the path could not carry, so
        the stream behind it is never blocked. Returns whether the message was taken.
        """
        if self._over_unsaved(len(raw) * len(self._topics[topic_name].destinations),
                              'refused_unsaved_local'):
            return False
        topic = self._topics[topic_name]
        limit = _lowest(self.config.max_message_bytes, self._transport_limit)
        if len(raw) > limit:
            self.counters.inc('local_too_large')
            whose = ('' if limit == self.config.max_message_bytes
                     else " of the transport (mm_bridge)")
            self._error_once(f'toolarge:{topic_name}',
                             f'a message of {len(raw)} bytes on {topic.local_topic!r} (topic '
                             f'{topic_name!r}) exceeds max_message_bytes{whose} = {limit:.0f}; it '
                             'is refused, not sent (later ones are counted as '
                             'local_too_large)')
            return False
        if ident is not None:
            if self._replays.seen(topic.name, ident):
                self.counters.inc('local_replays_dropped')
                return False
            self._replays.remember(topic.name, ident)
            self.store.stage_seen(topic.name, ident)
        seq = self._seqs.take(topic.name)
        payload = compress(topic.codec, raw)
        for dest in topic.destinations:
            queue = self._queues[(dest, topic.name)]
            item = Outgoing(seq=seq, payload=payload, raw_size=len(raw), codec=int(topic.codec),
                            stamp=now)
            self.store.stage_enqueue((dest, topic.name, seq, item.codec, item.raw_size, now,
                                      payload))
            for shed in queue.push(item):
                self.store.stage_dequeue(dest, topic.name, shed)
            self._busy[(dest, topic.name)] = None
            if not queue.skip_acked:
                self.store.stage_skip(dest, topic.name, queue.skip_through, False)
            self._staged_items.append(item)
        self.store.stage_next_seq(topic.name, seq + 1)
        self.counters.inc('local_messages')
        return True

    def check_envelope(self, env: EnvelopeData) -> bool:
        """
        Return whether an Envelope is authentic and well formed; count every refusal.

        Running open every Envelope is authentic. Well formed: its source is a robot id,
        its topic a shared topic's name, as the configuration allows them, and its seq, epoch
        and floor numbers a store can hold. Nothing of an Envelope that fails here touches
        any state: no stream, no epoch, no floor, no republisher.
        """
        check = self.auth.check_envelope(env)
        if check is Check.VALID_PREVIOUS_KEY:
            self.counters.inc('envelopes_previous_key')
        if check in (Check.VALID, Check.OPEN, Check.VALID_PREVIOUS_KEY):
            if not (ROBOT_ID.match(env.source) and SHARED_TOPIC.match(env.topic)):
                # Its republish topic would be no valid name (with no source, an absolute one).
                self.counters.inc('invalid_names')
                self._log_once('invalid_names', f'Envelope from {env.source!r} on '
                               f'{env.topic!r} dropped: not a robot id and a topic name (later '
                               'ones are counted as invalid_names)')
                return False
            if max(env.seq, env.epoch, env.floor) > MAX_STORED_INT:
                # No store numbers that high, and committing it would fail at every tick.
                self.counters.inc('invalid_seq')
                self._log_once(f'invalid_seq:{env.source}:{env.topic}',
                               f'Envelope from {env.source!r} on {env.topic!r} dropped: seq '
                               f'{env.seq}, epoch {env.epoch} or floor {env.floor} is above '
                               f'{MAX_STORED_INT} (later ones are counted as invalid_seq)')
                return False
            return True
        name = 'envelopes_unauthenticated' if check is Check.MISSING else 'envelopes_bad_auth'
        self.counters.inc(name)
        self._log_once(f'{name}:{env.source}:{env.topic}',
                       f'Envelope claiming to be from {env.source!r} on {env.topic!r} '
                       f'(seq {env.seq}, epoch {env.epoch}, floor {env.floor}) rejected: '
                       + ('it has no auth tag (is its source running without key_file?)'
                          if check is Check.MISSING else
                          'its auth tag does not match (forged, altered, or another key)'))
        return False

    def on_envelope(self, env: EnvelopeData, now: float, *, checked: bool = False) -> None:
        """Take one Envelope from the transport (`checked`: check_envelope passed it)."""
        if not checked and not self.check_envelope(env):
            return
        if env.destination != self.robot_id:
            self.counters.inc('envelopes_not_for_us')
            return
        if self._over_unsaved(len(env.payload), 'refused_unsaved_envelopes'):
            return  # not acknowledged: the source keeps it and resends
        if env.data_class not in RELIABLE:
            self.counters.inc('bad_data_class')
            self._log_once(f'dc:{env.source}:{env.topic}',
                           f'Envelope from {env.source!r} on {env.topic!r} has data_class '
                           f'{env.data_class} (expected 1 key or 2 mission-critical); dropped')
            return
        # An honest source's floor is the lowest seq it still holds: at most the seq of the
        # data it sends, one above a skip marker's. Anything else is no stream of ours.
        if env.floor > env.seq + (1 if env.is_skip_marker else 0):
            self.counters.inc('inconsistent_floor')
            self._log_once(f'floor:{env.source}:{env.topic}',
                           f'Envelope from {env.source!r} on {env.topic!r} has floor '
                           f'{env.floor} above its seq {env.seq}; rejected')
            return
        key = (env.source, env.topic)
        stream = self._streams.get(key)
        configured = self._topics.get(env.topic)
        expected = (configured.type_name if configured is not None
                    else stream.type_name if stream is not None else env.type_name)
        if env.type_name != expected:
            # Republishing it would put another type's bytes on the topic (and then drop
            # the real message with that seq as a duplicate): refused, not acknowledged.
            self.counters.inc('type_mismatch')
            self._error_once(f'type:{key}:{env.type_name}',
                             f'Envelope seq {env.seq} from {env.source!r} on {env.topic!r} '
                             f'carries type {env.type_name}, expected {expected}; refused '
                             '(later ones are counted as type_mismatch)')
            return
        if stream is None:
            if self._topics.get(env.topic) is None and not self.config.accept_unconfigured:
                self.counters.inc('unconfigured_topic')
                self._log_once(f'unconf:{env.topic}', f'Envelope on unconfigured topic '
                               f'{env.topic!r} from {env.source!r} dropped '
                               '(accept_unconfigured is false)')
                return
            stream = _Stream(env.source, env.topic, env.data_class, env.type_name,
                             self._fresh_state(env), env.epoch)
            self._streams[key] = stream
        elif env.epoch != stream.epoch and not self._switch_epoch(stream, env):
            return
        if env.floor > stream.state.received.cumulative + 1:
            # Acknowledged or shed at the source, and not in our state: we lost it.
            self.counters.inc('floor_advances')
            self._deliver(stream, stream.state.skip_through(env.floor - 1))
            self._mark(key)
        if env.is_skip_marker:
            released = stream.state.skip_through(env.seq)
            self.counters.inc('skip_markers')
            self._deliver(stream, released)
            self._mark(key)
            return
        refused = stream.state.classify(env.seq)
        if refused is Verdict.DUPLICATE:
            self.counters.inc('duplicates')
            self._touched[key] = self._touched.get(key, 0) + 1
            return
        if refused is not None:
            self.counters.inc(refused.value)
            self._log_once(f'{refused.value}:{key}',
                           f'Envelope seq {env.seq} from {env.source!r} on {env.topic!r} '
                           f'rejected: {refused.value.replace("_", " ")} (cumulative '
                           f'{stream.state.received.cumulative}, window '
                           f'{self.config.reorder_window})')
            return
        if env.raw_size > self.config.max_message_bytes or env.is_withheld:
            self._refuse_too_large(stream, env)
            return
        state = stream.state
        to_hold = state.ordered and env.seq > state.received.cumulative + 1
        if self._over_local_waiting(env.raw_size, to_hold=to_hold):
            return  # not acknowledged: the source keeps it and resends
        try:
            raw = decompress(env.codec, env.payload, env.raw_size,
                             max_bytes=self.config.max_message_bytes)
        except CodecError as error:
            self.counters.inc(error.reason)
            self._log_once(f'{error.reason}:{key}',
                           f'Envelope seq {env.seq} from {env.source!r} on {env.topic!r} '
                           f'dropped: {error} (not acknowledged, so the source resends it)')
            return
        verdict, ready = stream.state.accept(env.seq, raw)
        if verdict is Verdict.HELD:
            self.store.stage_hold(env.source, env.topic, env.seq, raw)
            self._held_bytes += len(raw)
            self.counters.inc('held')
        else:
            self._deliver(stream, ready, arrived=env.seq)
        self._mark(key)

    def _refuse_too_large(self, stream: _Stream, env: EnvelopeData) -> None:
        """
        Skip a message above the size limit for good: counted, acknowledged, never blocking.

        Above this receiver's max_message_bytes (refused before decoding) or withheld by its
        source (above a limit further up the path). Its seq counts as received without a
        delivery, so key data behind it is delivered in order past it; the Ack carries this
        receiver's limit, by which the source counts it as refused, not delivered.
        """
        reason = 'withheld_too_large' if env.is_withheld else 'payload_too_large'
        self.counters.inc(reason)
        self._error_once(f'{reason}:{env.source}:{env.topic}',
                         f'Envelope seq {env.seq} from {env.source!r} on {env.topic!r} of '
                         f'{env.raw_size} bytes is above '
                         + ('a limit on the path: its source withheld it'
                            if env.is_withheld else
                            f'max_message_bytes = {self.config.max_message_bytes}')
                         + '; skipped and acknowledged as refused, the stream goes on (later '
                         f'ones are counted as {reason})')
        self._deliver(stream, stream.state.refuse(env.seq))
        self._mark((env.source, env.topic))

    def _ordered(self, topic: str, data_class: int) -> bool:
        """
        Return whether a received stream is delivered in order: the receiver decides.

        Key data always is; mission-critical data only when this reporter configures the
        topic with `ordered` (the Envelope carries no ordering flag: the receiver must know
        it before the first message, and its own configuration is what it knows then).
        """
        if data_class == DataClass.KEY:
            return True
        known = self._topics.get(topic)
        return known is not None and known.ordered

    def _acks_held(self, key: tuple[str, str]) -> bool:
        """
        Return whether an ACK covers held messages (selective ranges beyond a gap).

        Key data held behind a gap is in the store, so it is acknowledged at once. Ordered
        mission-critical data is the paper's first design: acknowledged only once delivered,
        in order, so its source keeps (and resends) what arrived after a loss until the gap
        fills.
        """
        stream = self._streams[key]
        return not (stream.state.ordered and stream.data_class == DataClass.MISSION_CRITICAL)

    def _over_unsaved(self, size: int, counter: str) -> bool:
        """
        Refuse data that would take the uncommitted bytes over max_unsaved_bytes.

        Commits succeed every tick unless the disk fails (full): then staged data would
        grow without bound. The bound is for that case only: while commits succeed, data
        that would pass it is committed first, and a message alone is always taken (a
        single message above the bound, up to max_message_bytes, was once refused on every
        try, so it could never be sent or received). Local data refused here is counted (the
        node says so at ERROR); a refused Envelope is not acknowledged, so its source keeps
        it and resends it. Uncommitted payload: at most the bound, or one message.
        """
        if self.store.staged_bytes + size <= self.config.max_unsaved_bytes:
            return False
        if self.store.staged_bytes and not self.store.failing:
            # A healthy store: commit what waits now instead of refusing (a burst of large
            # messages within one tick). A failing commit marks the store failing; the
            # tick retries it and says so at ERROR.
            try:
                self._commit()
            except StoreError:
                pass
            else:
                self.counters.inc('early_commits')
        if not self.store.staged_bytes:
            return False  # one message alone is taken however large (max_message_bytes)
        self.counters.inc(counter)
        return True

    def local_waiting_bytes(self) -> int:
        """Return the received bytes in RAM on their way to the local subscribers."""
        return self._held_bytes + self._undelivered_bytes + self.local_backlog_bytes

    def _over_local_waiting(self, size: int, *, to_hold: bool) -> bool:
        """
        Refuse new data while the bytes for slow local subscribers are at their bound.

        Backpressure, not loss: the Envelope is not acknowledged, so its source keeps it
        (counted there as queued) and resends it once the subscribers caught up. Only new
        data counts: what was acknowledged already stays acknowledged. A message that would
        be delivered at once is always taken when nothing waits for the subscribers (only
        held key data, which may be waiting for it, or nothing at all), however large: so
        held data never blocks its own gap, and the bytes stay within the bound plus one
        message. Data to be held (key data above a gap) is taken only within the bound.
        """
        deliverable = self._undelivered_bytes + self.local_backlog_bytes
        total = deliverable + self._held_bytes
        if total + size <= self.config.max_local_waiting_bytes or not total or (
                not to_hold and not deliverable):
            return False
        self.counters.inc('refused_local_waiting')
        return True

    def _fresh_state(self, env: EnvelopeData) -> ReceiveStream:
        state = ReceiveStream(ordered=self._ordered(env.topic, env.data_class),
                              window=self.config.reorder_window)
        if env.floor > 1:
            state.received.advance_to(env.floor - 1)
        return state

    def _switch_epoch(self, stream: _Stream, env: EnvelopeData) -> bool:
        """
        Follow a source to a new store, or refuse a late copy from one it no longer has.

        The source's new store numbers from 1 again: the stream starts afresh, and key data
        held for a gap that can no longer fill is delivered first, in order.
        """
        key = (stream.source, stream.topic)
        if stream.epoch == 0:  # state written before epochs: take the first one seen
            stream.epoch = env.epoch
            self._mark(key)
            return True
        if env.epoch < stream.epoch or env.epoch in stream.retired:
            # Epochs only move forward: a late or replayed copy from a former store. The
            # Ack it earns carries the epoch followed here, so a source whose store was
            # made with its clock behind learns that it must move past it.
            self.counters.inc('stale_epoch')
            self._touched[key] = self._touched.get(key, 0) + 1
            self._log_once(f'stale:{key}:{env.epoch}',
                           f'Envelope from {env.source!r} on {env.topic!r} of epoch '
                           f'{env.epoch}, older than the epoch {stream.epoch} followed; '
                           'dropped')
            return False
        self._deliver(stream, sorted(stream.state.held.items()))
        stream.state.held.clear()
        stream.retired = (stream.retired + (stream.epoch,))[-RETIRED_EPOCHS:]
        stream.epoch = env.epoch
        stream.state = self._fresh_state(env)
        self.counters.inc('source_epochs')
        self._log_once(f'epoch:{key}:{env.epoch}',
                       f'{env.source!r} sends {env.topic!r} from a new store (epoch '
                       f'{env.epoch}); its sequence numbers restart, from {max(1, env.floor)}')
        self._mark(key)
        return True

    def _deliver(self, stream: _Stream, ready: list[tuple[int, bytes]], *,
                 arrived: int | None = None) -> None:
        for seq, payload in ready:
            if seq != arrived:  # it was held, so it is in the store's held table
                self.store.stage_release(stream.source, stream.topic, seq)
                self._held_bytes -= len(payload)
            self._undelivered_bytes += len(payload)
            self._deliveries.append(Delivery(stream.source, stream.topic, stream.type_name,
                                             stream.data_class, seq, payload, stream.epoch))
            self.store.stage_pending((stream.source, stream.topic, stream.epoch, seq,
                                      stream.data_class, stream.type_name, payload))

    def _mark(self, key: tuple[str, str]) -> None:
        self._dirty_streams.add(key)
        self._touched[key] = self._touched.get(key, 0) + 1

    def on_ack(self, ack: AckData, now: float) -> None:
        """Take one end-to-end Ack from the transport."""
        check = self.auth.check_ack(ack)
        if check is Check.VALID_PREVIOUS_KEY:
            self.counters.inc('acks_previous_key')
        elif check is Check.MISSING or check is Check.BAD:
            name = 'acks_unauthenticated' if check is Check.MISSING else 'acks_bad_auth'
            self.counters.inc(name)
            self._log_once(f'{name}:{ack.source}:{ack.topic}',
                           f'Ack claiming to be from {ack.source!r} on {ack.topic!r} '
                           f'(cumulative {ack.cumulative}) rejected: '
                           + ('no auth tag' if check is Check.MISSING else
                              'its auth tag does not match'))
            return
        if ack.destination != self.robot_id:
            self.counters.inc('acks_not_for_us')
            return
        if self.epoch < ack.epoch < MAX_STORED_INT and self.auth.enabled:
            # The receiver follows an epoch of ours newer than this store's (made while the
            # clock was behind, or restored from an old copy): move past it, so it starts a
            # fresh stream from our floor instead of dropping everything as stale. (No store
            # holds an epoch past MAX_STORED_INT: such an Ack is of another epoch.)
            self._move_epoch_past(ack.epoch, f'{ack.source!r} acknowledges {ack.topic!r} '
                                  f'of epoch {ack.epoch}, newer than this store\'s')
            return
        if ack.epoch != self.epoch:
            self.counters.inc('acks_other_epoch')
            self._log_once(f'ackepoch:{ack.source}', f'Ack from {ack.source!r} on '
                           f'{ack.topic!r} is for epoch {ack.epoch}, not this store\'s '
                           f'{self.epoch}; ignored')
            return
        key = (ack.source, ack.topic)
        if ack.max_message_bytes:
            self._dest_limits[ack.source] = ack.max_message_bytes
        queue = self._queues.get(key)
        if queue is None:
            self.counters.inc('acks_unknown_queue')
            self._log_once(f'ackq:{key}', f'Ack from {ack.source!r} for topic {ack.topic!r}, '
                           'which this robot does not send there; ignored')
            return
        if ack.cumulative >= self._seqs.peek(ack.topic):
            self.counters.inc('acks_beyond_sent')
            self._log_once(f'ackbeyond:{key}',
                           f'Ack from {ack.source!r} on {ack.topic!r} covers seq '
                           f'{ack.cumulative}, above anything sent (next seq '
                           f'{self._seqs.peek(ack.topic)}): the peer kept state of an older '
                           'store of this robot')
            if self.auth.enabled:
                # Authentic, so this store went back in time (restored from a copy): its
                # sequence numbers were reused. Applying the Ack would drop what the peer
                # never had; a new epoch makes the peer start afresh from our floor.
                self._move_epoch_past(ack.epoch, 'an authentic Ack covers sequence numbers '
                                      'this store has not sent')
                return
        out = queue.ack(ack.cumulative, ack.ranges, now, self._rtt[ack.source].rto_s,
                        refused_above=ack.max_message_bytes)
        for seq in out.acked:
            self.store.stage_dequeue(ack.source, ack.topic, seq)
        if out.skip_acked:
            self.store.stage_skip(ack.source, ack.topic, queue.skip_through, True)
        if out.refused:
            self.counters.inc('refused_too_large', len(out.refused))
            self._error_once(f'refused:{key}',
                             f'{ack.source!r} refused seq {out.refused[0]} of {ack.topic!r} '
                             'as above a message-size limit on the path (its '
                             f'max_message_bytes = {ack.max_message_bytes}, this robot\'s '
                             f'{self.config.max_message_bytes}, the transport\'s '
                             f'{self._transport_limit or "not said"}): lost by policy, the '
                             'stream goes on (later ones are counted as refused_too_large)')
        delivered = len(out.acked) - len(out.refused)
        if delivered:
            self.counters.inc('acked_messages', delivered)
            self.counters.inc(f'acked_messages.{ack.source}', delivered)
            self._meters[key].acked(out.acked_bytes, now)
        if out.rtt_s is not None:
            self._rtt[ack.source].sample(out.rtt_s)

    def _move_epoch_past(self, epoch: int, why: str) -> None:
        old = self.epoch
        self.epoch = new_epoch(above=max(epoch, old))
        self.store.stage_epoch(self.epoch)  # committed before anything of it is sent
        self.counters.inc('epoch_moves')
        self._log_once(f'epochmove:{self.epoch}', f'{why}: this store moves from epoch {old} '
                       f'to {self.epoch}; receivers restart its streams from the floor')

    def on_link_status(self, peers: list[PeerLinkData], now: float, *,
                       carries_up_to_bytes: int = 0) -> None:
        """Take the transport's view of each peer link (and its message limit, 0: not said)."""
        if carries_up_to_bytes and carries_up_to_bytes != self._transport_limit:
            self._transport_limit = carries_up_to_bytes
            if carries_up_to_bytes < self.config.max_message_bytes:
                self._error_once(f'transportlimit:{carries_up_to_bytes}',
                                 f'the transport (mm_bridge) carries messages up to '
                                 f'{carries_up_to_bytes} bytes, below this reporter\'s '
                                 f'max_message_bytes = {self.config.max_message_bytes}: larger '
                                 'ones are refused (local_too_large) or, queued already, '
                                 'withheld (refused_too_large); give both the same value')
        for peer in peers:
            pacer = self._pacers.get(peer.peer)
            if pacer is None:
                continue
            was_connected = pacer.connected
            self._rtt[peer.peer].note_link_rtt(peer.rtt_s)
            pacer.report(connected=peer.connected, rate_bytes_per_s=peer.send_rate_bytes_per_s,
                         queued_bytes=peer.queued_bytes, now=now)
            if pacer.connected and not was_connected:
                self.counters.inc('reconnects')
                # What the transport still holds goes first: no resend before it could have.
                start = now + pacer.level(now) / pacer.rate_bytes_per_s
                for (dest, _), queue in self._queues.items():
                    if dest == peer.peer:
                        queue.restart_timers(start)

    # -- the commit tick ----------------------------------------------------------------------

    def tick(self, now: float) -> TickOutput:
        """
        Commit staged state, then release deliveries, ACKs and Envelopes.

        The caller publishes the deliveries (at once, or paced over later ticks), then calls
        `mark_published` with those published: until then each stays pending in the store
        and is published after a restart.
        """
        self._commit()
        out = TickOutput(deliveries=self._deliveries)
        self._deliveries = []
        # Handed to the node, which says what it still holds through local_backlog_bytes
        # (set before the next input is taken).
        self._undelivered_bytes = 0
        for d in out.deliveries:
            self._handed_out[(d.source, d.topic, d.epoch, d.seq)] = None
        self.counters.inc('delivered', len(out.deliveries))
        for key, count in self._touched.items():
            self._acks.received(key, now, count)
        self._touched.clear()
        for key in self._acks.due(now):
            out.acks.append(self._ack_for(key, now))
        self.counters.inc('acks_sent', len(out.acks))
        out.envelopes = self._release(now)
        return out

    def _commit(self) -> None:
        """Commit everything staged (raises StoreError, and keeps it staged, if that fails)."""
        self._stage_confirmed()
        self._stage_recv_states()
        self.store.flush()
        for item in self._staged_items:
            item.durable = True
        self._staged_items.clear()

    def _stage_recv_states(self) -> None:
        for key in self._dirty_streams:
            s = self._streams[key]
            self.store.stage_recv_state(s.source, s.topic, s.data_class, s.type_name,
                                        s.state.received.cumulative,
                                        encode_ranges(s.state.received.ranges()),
                                        s.epoch, s.retired)
        self._dirty_streams.clear()

    def _stage_confirmed(self) -> None:
        for source, topic, epoch, seq in self._confirmed:
            self.store.stage_published(source, topic, epoch, seq)
        self._confirmed = []

    def mark_published(self, deliveries: Iterable[Delivery] | None = None) -> None:
        """
        Commit that deliveries were published (None: all handed out).

        A second, small commit right after the publish: a kill now republishes a delivery
        only if it lands between the publish and this commit.
        """
        if deliveries is None:
            keys = list(self._handed_out)
            self._handed_out.clear()
        else:
            keys = [(d.source, d.topic, d.epoch, d.seq) for d in deliveries]
            for key in keys:
                self._handed_out.pop(key, None)
        self._confirmed.extend(keys)
        if self._confirmed:
            self._stage_confirmed()
            self.store.flush()

    @property
    def unconfirmed_deliveries(self) -> int:
        """Return how many deliveries were handed out and not yet confirmed published."""
        return len(self._handed_out)

    def close(self) -> None:
        """
        Commit everything and close the store; call after publishing the last tick's output.

        What was received but not yet published (or not acknowledged by the local
        subscribers) is committed as pending, so it is published at the next start, and the
        source is not asked to resend what it sent.
        """
        self._stage_confirmed()
        self._stage_recv_states()
        self.store.close()

    def _ack_for(self, key: tuple[str, str], now: float) -> AckData:
        stream = self._streams[key]
        received = stream.state.received
        ranges = received.ranges(limit=self.config.max_ack_ranges) if self._acks_held(key) \
            else ()
        ack = AckData(source=self.robot_id, destination=key[0], topic=key[1],
                      cumulative=received.cumulative, ranges=tuple(ranges),
                      stamp_s=now, epoch=stream.epoch,
                      max_message_bytes=self.config.max_message_bytes)
        return replace(ack, auth=self.auth.sign_ack(ack)) if self.auth.enabled else ack

    def _release(self, now: float) -> list[EnvelopeData]:
        envelopes: list[EnvelopeData] = []
        groups: dict[str, list[list[SendQueue]]] = {}
        # Only queues with something to send or to wait for: idle topics cost nothing.
        for key in list(self._busy):
            queue = self._queues[key]
            if not len(queue) and queue.skip_acked:
                del self._busy[key]
                continue
            dest, topic = key
            priority = self._topics[topic].data_class.release_priority
            rows = groups.setdefault(dest, [[], [], []])
            rows[priority].append(queue)
        if groups and not self.transport_matched:
            self.counters.inc('release_held_unmatched')
            return envelopes
        for dest, rows in groups.items():
            pacer = self._pacers[dest]
            if not pacer.connected:
                continue
            rtt = self._rtt[dest]
            for queues in rows:
                self._release_group(queues, pacer, rtt, now, envelopes)
        if envelopes:
            self.counters.inc('envelopes_sent', len(envelopes))
        return envelopes

    def _release_group(self, queues: list[SendQueue], pacer: LinkPacer, rtt: RttEstimator,
                       now: float, out: list[EnvelopeData]) -> None:
        """Round-robin over queues of one priority while the pacer allows."""
        active = queues
        while active:
            still = []
            for queue in active:
                if not pacer.may_send(now):
                    return
                queued_s = pacer.level(now) / pacer.rate_bytes_per_s
                item = queue.take_due(now, rtt.rto_s, rtt.ceiling_s, queued_s,
                                      pacer.rate_bytes_per_s, pacer.drained_bytes(now),
                                      silent_max_s=rtt.max_rto_s)
                if item is None:
                    continue
                if isinstance(item, Outgoing) and item.sends > 1:
                    rtt.back_off(now)
                env = self._envelope(queue, item)
                pacer.sent(len(env.payload) + ENVELOPE_OVERHEAD_BYTES, now)
                if isinstance(item, Outgoing):
                    item.handed_mark = pacer.handed_bytes
                out.append(env)
                still.append(queue)
            active = still

    def _envelope(self, queue: SendQueue, item: Outgoing | SkipMarker) -> EnvelopeData:
        topic = self._topics[queue.topic]
        floor = queue.lowest_seq(default=self._seqs.peek(topic.name))
        if isinstance(item, SkipMarker):
            # Everything below it not held was shed or acknowledged; the receivers' floor
            # rule accepts at most one above a marker (later data carries the rest).
            env = EnvelopeData(self.robot_id, queue.destination, topic.name, topic.type_name,
                               int(topic.data_class), item.seq, 0, 0, b'', 0.0,
                               self.epoch, min(floor, item.seq + 1))
        else:
            if item.sends > 1:
                self.counters.inc('resends')
            # Above a limit on the path (the destination's or the transport's): sent withheld,
            # without its payload, so the receiver skips it at once and the link carries
            # nothing it would refuse. The Ack that covers it counts it as refused.
            item.withheld = item.withheld or item.raw_size > _lowest(
                self._dest_limits.get(queue.destination, 0), self._transport_limit)
            env = EnvelopeData(self.robot_id, queue.destination, topic.name, topic.type_name,
                               int(topic.data_class), item.seq, item.codec, item.raw_size,
                               b'' if item.withheld else item.payload, item.stamp,
                               self.epoch, floor)
        return replace(env, auth=self.auth.sign_envelope(env)) if self.auth.enabled else env

    # -- metrics ----------------------------------------------------------------------------

    def buffer_status(self, now: float) -> BufferStatusData:
        """
        Return every queue's size, age, drain rate and estimated transfer time.

        The ETA uses the measured ACK rate, at most the rate the transport reports for the
        link, and that reported rate until ACKs over a second measured one. While the
        transport says the peer is unreachable nothing drains, so a non-empty queue's is inf.
        """
        entries = []
        per_dest: dict[str, list[float]] = {}
        for (dest, topic), queue in sorted(self._queues.items()):
            meter = self._meters[(dest, topic)]
            rate = meter.rate(now)
            eta_rate = self._eta_rate(dest, rate, meter.measured(now), queue.queued_bytes,
                                      len(queue))
            oldest = queue.oldest_stamp()
            entries.append(TopicBufferData(
                topic=topic, destination=dest, data_class=int(self._topics[topic].data_class),
                queued_messages=len(queue), queued_bytes=queue.queued_bytes,
                oldest_age_s=max(0.0, now - oldest) if oldest is not None else 0.0,
                rate_bytes_per_s=rate, eta_s=eta_s(queue.queued_bytes, eta_rate),
                shed_messages=queue.shed_messages))
            acc = per_dest.setdefault(dest, [0.0, 0.0, 0.0, 0.0])
            acc[0] += queue.queued_bytes
            acc[1] += rate
            acc[2] = max(acc[2], float(meter.measured(now)))
            acc[3] += len(queue)
        total_eta = max((eta_s(int(b), self._eta_rate(d, r, bool(m), int(b), int(n)))
                         for d, (b, r, m, n) in per_dest.items()), default=0.0)
        return BufferStatusData(
            robot=self.robot_id, stamp_s=now, topics=tuple(entries),
            total_messages=sum(e.queued_messages for e in entries),
            total_bytes=sum(e.queued_bytes for e in entries),
            total_eta_s=total_eta)

    def _eta_rate(self, dest: str, measured_rate: float, measured: bool, queued_bytes: int,
                  queued_messages: int) -> float:
        pacer = self._pacers[dest]
        if not pacer.connected:
            return 0.0
        if not pacer.reported:
            return measured_rate
        # The link's rate carries Envelope overhead too; in payload bytes it is a little less.
        mean = queued_bytes / queued_messages if queued_messages else 0.0
        link = pacer.rate_bytes_per_s * (mean / (mean + ENVELOPE_OVERHEAD_BYTES) if mean else 1.0)
        # Nothing drains faster than the transport carries it (the first window after a
        # reconnect is acknowledged in a burst that would otherwise look like the rate).
        return min(measured_rate, link) if measured else link

    def health(self) -> dict[str, float]:
        """Return what /diagnostics shows: counters and a few gauges."""
        out: dict[str, float] = dict(self.counters)
        out['receive_streams'] = len(self._streams)
        out['held_messages'] = sum(len(s.state.held) for s in self._streams.values())
        out['store_commits'] = self.store.commits
        out['resend_probes'] = sum(q.probes for q in self._queues.values())
        out['spurious_resends'] = sum(q.spurious_resends for q in self._queues.values())
        out['held_resends'] = sum(q.held_resends for q in self._queues.values())
        out['silent_holds'] = sum(q.silent_holds for q in self._queues.values())
        for (dest, topic), queue in self._queues.items():
            if queue.shed_messages:  # by the queue bounds (overload policy), per queue
                out[f'shed_messages.{topic}.{dest}'] = queue.shed_messages
        for dest, rtt in sorted(self._rtt.items()):
            out[f'rto_s.{dest}'] = rtt.rto_s
            out[f'rto_ceiling_s.{dest}'] = rtt.ceiling_s
            out[f'rtt_outliers.{dest}'] = rtt.outliers
            out[f'srtt_s.{dest}'] = rtt.srtt_s if not math.isnan(rtt.srtt_s) else -1.0
            out[f'connected.{dest}'] = float(self._pacers[dest].connected)
        return out
