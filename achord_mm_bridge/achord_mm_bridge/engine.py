"""
The bridge protocol without sockets: datagrams in, datagrams and messages out.

`Engine` owns one `PeerLink` per peer (peer_link.py: ARQ sender and receiver, liveness,
link scheduler, per-topic queues, reassembly) and is driven by three calls with an injected `now`:
`submit` (a message to send), `receive` (a datagram that arrived) and `poll` (what to send
now); time-sensitive samples take `submit_latest` and `take_latest` instead (latest
value wins, lifespan, never retransmitted: no ARQ at all). A hop ACK towards a peer rides in
the first DATA datagram that leaves for it (an ACK frame goes only when none does in time).
transport.py only moves bytes between this and a socket; the fuzz and loss tests drive it
directly, exactly and fast.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import replace
import enum
import math
from typing import Callable, Mapping, NamedTuple

from achord_mm_bridge.arq import InFlight, WIRE_OVERHEAD_BYTES
from achord_mm_bridge.auth import Authenticator, Verdict
from achord_mm_bridge.framing import (
    Ack, Channel, DATA_HEADER_BYTES, decode, decode_ack_frame, decode_data_payload, decode_probe,
    decode_segments, decode_ts_body, encode_ack, encode_probe, encode_segment_header,
    encode_ts_body, epoch_tag, expand_seq, FLAG_ACK, FLAG_NAMES_LOST, FLAG_TYPE_MASK, FrameType,
    FramingError, HEADER, HEADER_BYTES, implicit, MAGIC, make_flags, MAX_CHUNKS,
    MAX_DATAGRAM_BYTES, MAX_SEGMENT_HEADER_BYTES, MIN_ACK_BYTES, pack_short_header,
    PROBE_HEADER_BYTES, ProbeBody, SEG_CHANNEL, SEG_CODEC_MASK, segment_flags,
    segment_header_bytes, ts_overhead_bytes, TsBody, VERSION)
from achord_mm_bridge.engine_config import EngineConfig, TimeSensitiveTopic
from achord_mm_bridge.freshness import FreshnessFilter
from achord_mm_bridge.latest_slot import LatestSlots, Put, Sample
from achord_mm_bridge.names import Names, NamesError, UnknownNameError
from achord_mm_bridge.peer_link import LinkStats, LinkView, MAX_WINDOW, OutMessage, PeerLink
from achord_mm_bridge.peers import Peer, PeerTable, sender_id_of
from achord_mm_bridge.reassembly import chunk_count, Outcome
from achord_mm_bridge.token_bucket import Allocation

# Fastest repeat of a probe the peer asked for (it has no session for our stream yet).
PROBE_RETRY_S = 0.01
# Local send errors that mean the link is gone (no route, interface down).
LINK_ERRORS = frozenset({'ENETUNREACH', 'EHOSTUNREACH', 'ENETDOWN', 'EHOSTDOWN',
                         'EADDRNOTAVAIL'})

_DATA = int(FrameType.DATA)
_ACK = int(FrameType.ACK)
_PROBE = int(FrameType.PROBE)
_TS = int(FrameType.TIME_SENSITIVE)
_TS_FLAGS_OPEN = make_flags(FrameType.TIME_SENSITIVE, authenticated=False)
_TS_FLAGS_AUTH = make_flags(FrameType.TIME_SENSITIVE, authenticated=True)
# A piece shorter than this (unless it ends its message) does not start in a nearly full
# datagram: its segment header would cost more than the room it fills.
MIN_PIECE_BYTES = 64
# An ACK's fixed part at its largest (epoch, cum, delay and bitmap length varints).
ACK_FIXED_MAX_BYTES = MIN_ACK_BYTES + 9 + 4 + 1
# ACKs that carry the names-lost flag after each short-form name the receiver lacked (the
# flag is repeated because ACKs can be lost; the sender's reaction is idempotent).
NAMES_LOST_ACKS = 4
# A piggybacked ACK's bitmap takes at most this share of a DATA datagram's room.
PIGGYBACK_ROOM_SHARE = 4
_TS_VERDICT_COUNTERS = {Verdict.DUPLICATE: 'drop_ts_replayed', Verdict.TOO_OLD: 'drop_ts_too_old'}


class SubmitResult(enum.Enum):
    """Whether a message was taken."""

    QUEUED = 'queued'
    UNKNOWN_PEER = 'unknown_peer'
    FULL = 'full'
    TOO_LARGE = 'too_large'
    UNCONFIGURED = 'unconfigured'  # a time-sensitive sample of a topic without a share
    BAD_NAMES = 'bad_names'  # names the name header cannot carry (names.py limits)


class Delivery(NamedTuple):
    """A complete message from a peer."""

    peer: str
    topic_id: int
    channel: Channel
    codec: int
    data: bytes
    #: The names its header carried (names.py: source, destination, topic[, type_name]).
    names: tuple[str, ...] = ()


def _put_piece(parts: list, msg: OutMessage, offset: int, take: int) -> int:
    """Append one segment (header and `take` bytes of msg from `offset`); return its size."""
    head = encode_segment_header(msg.flags, msg.msg_id, msg.topic_id, msg.size, offset, take)
    parts.append(head)
    parts.append(msg.view[offset:offset + take])
    return len(head) + take


class Engine:
    """One robot's bridge protocol state."""

    def __init__(self, config: EngineConfig, peers: PeerTable, auth: Authenticator, now: float,
                 *, resolve: Callable[[str, int], tuple] = lambda host, port: (host, port)
                 ) -> None:
        if not 1 <= config.window <= MAX_WINDOW:
            raise ValueError(f'window {config.window} is out of range 1..{MAX_WINDOW}')
        if not HEADER_BYTES + 16 + MAX_SEGMENT_HEADER_BYTES <= config.datagram_bytes \
                <= MAX_DATAGRAM_BYTES:
            raise ValueError(f'datagram_bytes {config.datagram_bytes} is out of range')
        self.config = config
        self.peers = peers
        self.auth = auth
        self.resolve = resolve
        self.wire_id = sender_id_of(config.robot_id)
        self.epoch = config.epoch
        # The segment bytes one DATA datagram carries (segment headers and pieces) at the
        # base size; a link whose path MTU discovery found more fills its own (pmtu.size).
        self._data_overhead = DATA_HEADER_BYTES + auth.overhead_bytes
        self.chunk_bytes = config.datagram_bytes - self._data_overhead
        #: Whether links discover their path MTU (enable_path_mtu_discovery: the socket's DF).
        self.pmtu_enabled = False
        self._data_flags = make_flags(FrameType.DATA, authenticated=auth.enabled)
        self.counters: Counter[str] = Counter()
        self.delivered: deque[Delivery] = deque()
        self.links: dict[str, PeerLink] = {}
        self._turn = 0
        # Time-sensitive samples that arrived, newest per key, until the node takes them.
        self.ts_arrived = LatestSlots()
        self.ts_fresh = FreshnessFilter()
        #: Grows with every time-sensitive sample that arrived (the transport wakes the node).
        self.ts_arrivals = 0
        for peer in peers.by_id.values():
            self._add_link(peer, now)

    def _add_link(self, peer: Peer, now: float) -> None:
        link = self.links[peer.robot_id] = PeerLink(peer, self.resolve(peer.host, peer.port),
                                                    self.config, now)
        if self.pmtu_enabled:
            link.pmtu.enable(now)

    def enable_path_mtu_discovery(self, now: float) -> bool:
        """
        Let every link discover its path MTU up to `max_datagram_bytes` (pmtu.py).

        Only for a socket that sets DF and does not fragment (transport.py, Linux
        IP_PMTUDISC_PROBE): otherwise a probe crosses as IP fragments and says nothing.
        Return whether there is anything to discover (max_datagram_bytes > datagram_bytes).
        """
        self.pmtu_enabled = self.config.max_datagram_bytes > self.config.datagram_bytes
        if self.pmtu_enabled:
            for link in self.links.values():
                link.pmtu.enable(now)
        return self.pmtu_enabled

    def disable_path_mtu_discovery(self) -> None:
        """Send every link at `datagram_bytes` again, undiscovered (the socket fragments)."""
        self.pmtu_enabled = False
        for link in self.links.values():
            link.pmtu.disable()

    def set_topic_rates(self, allocations: Mapping[str, Allocation],
                        time_sensitive: Mapping[str, TimeSensitiveTopic], now: float) -> None:
        """Apply changed topic shares to every link (queues and ARQ state are kept)."""
        self.config = replace(self.config, allocations=dict(allocations),
                              time_sensitive=dict(time_sensitive))
        for link in self.links.values():
            link.set_topic_rates(self.config, now)

    def update_peer(self, peer: Peer, now: float) -> None:
        """Apply a peer added or moved in the peer table."""
        link = self.links.get(peer.robot_id)
        if link is None:
            self._add_link(peer, now)
            return
        link.peer = peer
        link.addr = self.resolve(peer.host, peer.port)
        link.set_rate(peer.rate_bytes_per_s)

    def submit(self, peer_id: str, topic: str, data: bytes, *, channel: Channel = Channel.ENVELOPE,
               codec: int = 0, priority: int | None = None, names: Names = ()
               ) -> SubmitResult:
        """
        Queue a message for a peer; refuse it when the peer's queue bound is reached.

        `priority` (lower first) applies to a topic without a configured allocation. `names`
        travel in the message's name header (names.py), by index once the peer holds them.
        """
        link = self.links.get(peer_id)
        if link is None:
            self.counters['submit_unknown_peer'] += 1
            return SubmitResult.UNKNOWN_PEER
        if len(data) > self.config.max_message_bytes:
            self.counters['submit_too_large'] += 1
            return SubmitResult.TOO_LARGE
        if link.queued_bytes and link.queued_bytes + len(data) > self.config.max_queued_bytes:
            # Full even without its name header: refused before it is copied and before it
            # spends a dictionary index (the exact check, with the header, follows).
            self.counters['submit_full'] += 1
            return SubmitResult.FULL
        try:
            msg = OutMessage(topic, segment_flags(codec, channel), data, names, link.names_out)
        except ValueError:  # more than MAX_NAMES names, or one over MAX_NAME_BYTES
            self.counters['submit_bad_names'] += 1
            return SubmitResult.BAD_NAMES
        size = msg.size
        count = chunk_count(size, self.chunk_bytes)
        if size > self.config.max_message_bytes or count > MAX_CHUNKS:
            self.counters['submit_too_large'] += 1
            return SubmitResult.TOO_LARGE
        if link.queued_bytes + size > self.config.max_queued_bytes and link.queued_bytes:
            self.counters['submit_full'] += 1
            return SubmitResult.FULL
        msg.msg_id = link.next_msg_id
        link.next_msg_id += 1
        queue = link.queues.get(topic)
        if queue is None:
            queue = link.queues[topic] = deque()
            link.backlog[topic] = 0
            if priority is not None:
                link.scheduler.priorities.setdefault(topic, priority)
        queue.append(msg)
        link.backlog[topic] += size if size else 1
        link.queued_bytes += size
        self.counters['messages_submitted'] += 1
        if names:
            self.counters['names_short' if msg.short else 'names_full'] += 1
        return SubmitResult.QUEUED

    def ts_room_bytes(self, sample: Sample) -> int:
        """Return the largest sample of this source, destination and topic one frame carries."""
        try:
            names = ts_overhead_bytes(sample.source, sample.destination, sample.topic)
        except ValueError:
            return -1
        return self.config.datagram_bytes - HEADER_BYTES - self.auth.overhead_bytes - names

    def submit_latest(self, peer_id: str, sample: Sample) -> SubmitResult:
        """
        Put a time-sensitive sample in its slot towards a peer: it replaces an unsent older one.

        It is sent once, when the topic's bucket and the link allow, or dropped at the end of
        its lifespan; never queued behind anything and never retransmitted.
        """
        link = self.links.get(peer_id)
        if link is None:
            self.counters['ts_unknown_peer'] += 1
            return SubmitResult.UNKNOWN_PEER
        if sample.topic not in link.ts_buckets:
            return SubmitResult.UNCONFIGURED
        if len(sample.data) > self.ts_room_bytes(sample):
            return SubmitResult.TOO_LARGE
        put = link.ts_slots.put(sample)
        if put is Put.FULL:
            self.counters['ts_slots_full'] += 1
            return SubmitResult.FULL
        self.counters['ts_submitted'] += 1
        if put is not Put.STORED:
            self.counters['ts_' + put.value] += 1
        return SubmitResult.QUEUED

    def take_latest(self, now: float) -> list[Sample]:
        """Return the time-sensitive samples that arrived, newest per key, within lifespan."""
        samples, expired = self.ts_arrived.take_all(now)
        if expired:
            self.counters['ts_expired_unpublished'] += expired
        return samples

    def _control(self, link: PeerLink, frame: FrameType, body: bytes) -> bytes:
        link.ctrl_seq += 1
        flags = make_flags(frame, authenticated=self.auth.enabled)
        if frame is FrameType.ACK:
            flags |= self._names_lost_flag(link)
        return self._short_datagram(flags, link.ctrl_seq, body)

    def _short_datagram(self, flags: int, seq: int, payload: bytes) -> bytes:
        """Return the sealed DATA, ACK or PROBE datagram `seq` (full) carrying `payload`."""
        return self.auth.seal(pack_short_header(flags, self.wire_id, self.epoch, seq) + payload,
                              implicit(self.epoch, seq))

    def _ack_body(self, link: PeerLink, now: float, max_mask_bytes: int) -> bytes:
        receiver = link.receiver
        window = receiver.window
        cum = window.cum if window.started else 0
        return encode_ack(link.peer_epoch or 0, cum, window.mask if window.started else 0,
                          receiver.ack_delay(now), max_mask_bytes=max_mask_bytes)

    def _ack_datagram(self, link: PeerLink, now: float) -> bytes:
        room = self.config.datagram_bytes - DATA_HEADER_BYTES - self.auth.overhead_bytes - \
            ACK_FIXED_MAX_BYTES
        return self._control(link, FrameType.ACK, self._ack_body(link, now, room))

    def _piggyback(self, link: PeerLink, now: float, room: int) -> bytes:
        """Return the ACK to carry in a DATA datagram with `room` bytes free (b'': none)."""
        if not link.receiver.ack_pending or link.peer_epoch is None:
            return b''
        ack = self._ack_body(link, now, self.chunk_bytes // PIGGYBACK_ROOM_SHARE)
        return ack if len(ack) <= room else b''

    def _acked_in_data(self, link: PeerLink) -> int:
        """Record an ACK riding in a DATA datagram; return the flags it adds to it."""
        link.receiver.ack_sent()
        self.counters['acks_piggybacked'] += 1
        return self._names_lost_flag(link)

    def _names_lost_flag(self, link: PeerLink) -> int:
        """Return the names-lost flag for an ACK leaving now (0 when not due)."""
        if not link.names_lost_acks:
            return 0
        if not link.names_in.missing:  # defined since: the sender has reacted
            link.names_lost_acks = 0
            return 0
        link.names_lost_acks -= 1
        self.counters['names_lost_sent'] += 1
        return FLAG_NAMES_LOST

    def poll(self, now: float, out: list) -> None:
        """Append (datagram, addr) pairs to send now: ACKs, probes, retransmissions, data."""
        budget = self.config.max_batch
        links = list(self.links.values())
        # Start at a different peer each time so a saturated one cannot starve the others.
        self._turn = (self._turn + 1) % max(1, len(links))
        for link in links[self._turn:] + links[:self._turn]:
            if link.liveness.update(now):
                self.counters['link_down'] += 1
            # A due ACK goes first; it rides in this turn's first DATA datagram if there is
            # one (inserted here otherwise).
            ack_at = len(out)
            liveness = link.liveness
            since_probe = now - liveness.last_probe
            # Data waits for a session; a peer we hear all the time never makes a keepalive
            # due, so a lost session probe is retried at the fast probe period until an ACK
            # confirms the session (else it waits until the peer falls silent).
            opening = link.peer_epoch is not None and not link.session_ok and \
                link.queued_bytes > 0 and since_probe >= liveness.unreachable_probe_s
            retry = link.want_probe and since_probe >= PROBE_RETRY_S
            if liveness.probe_due(now) or opening or retry:
                link.want_probe = False
                body = encode_probe(link.peer_epoch or 0, link.sender.base)
                out.append((self._control(link, FrameType.PROBE, body), link.addr))
                link.liveness.probed(now)
                link.probe_sent(now)
                self.counters['probes_sent'] += 1
            if link.pmtu_reply is not None or link.pmtu.active:
                self._path_mtu(link, now, out)
            if link.ts_slots:
                budget -= self._send_latest(link, now, out, budget)
            if liveness.connected and link.session_ok and not link.paused and budget > 0:
                budget -= self._send_data(link, now, out, budget)
            if link.receiver.ack_due <= now and link.peer_epoch is not None:
                out.insert(ack_at, (self._ack_datagram(link, now), link.addr))
                link.receiver.ack_sent()
                self.counters['acks_sent'] += 1

    def _path_mtu(self, link: PeerLink, now: float, out: list) -> None:
        """Acknowledge the peer's path MTU probe; send our own when one is due."""
        if link.pmtu_reply is not None:
            ack_id, ack_size = link.pmtu_reply
            link.pmtu_reply = None
            body = encode_probe(link.peer_epoch or 0, link.sender.base, ack_id=ack_id,
                                ack_size=ack_size)
            out.append((self._control(link, FrameType.PROBE, body), link.addr))
            self.counters['pmtu_acks_sent'] += 1
        pmtu = link.pmtu
        liveness = link.liveness
        if not (pmtu.active and liveness.connected and link.session_ok):
            return  # (paused for silence, it still probes: a black hole looks like that)
        before = pmtu.size
        size = pmtu.poll(now, liveness.last_heard)
        if size:
            probe_id = pmtu.sent(size, now, self._probe_timeout(link))
            body = encode_probe(link.peer_epoch or 0, link.sender.base, probe_id=probe_id,
                                body_bytes=size - PROBE_HEADER_BYTES - self.auth.overhead_bytes)
            datagram = self._control(link, FrameType.PROBE, body)
            out.append((datagram, link.addr))
            link.link_bucket.charge(len(datagram) + WIRE_OVERHEAD_BYTES)
            self.counters['pmtu_probes_sent'] += 1
        self._size_changed(link, before, now)

    @staticmethod
    def _probe_timeout(link: PeerLink) -> float:
        """Return how long a path MTU probe's acknowledgement may take: the RTO, unbacked."""
        rto = link.sender.rto
        if rto.srtt is None:
            return rto.initial_s
        return min(max(rto.srtt + max(rto.granularity_s, rto.K * rto.rttvar), rto.min_s),
                   rto.max_s)

    def _size_changed(self, link: PeerLink, before: int, now: float) -> None:
        """Follow up a change of the link's datagram size; rebuild what no longer fits."""
        size = link.pmtu.size
        if size == before:
            return
        if size > before:
            self.counters['pmtu_raised'] += 1
            return
        self.counters['pmtu_lowered'] += 1
        self._rebuild_inflight(link, size, now)

    def _rebuild_inflight(self, link: PeerLink, size: int, now: float) -> None:
        """
        Cut every unacknowledged datagram longer than `size` to fit, under its own seq.

        It could never arrive as it was (the path shrank). Its first pieces stay in it (a
        piece cut at the room left); the rest go to `link.leftover`, sent in new datagrams
        before any new data. Each message's `unacked` counts leftover pieces as in flight.
        If the original did arrive after all, the rebuilt copy is dropped as a duplicate seq
        and the leftover pieces as duplicate pieces (reassembly.py): nothing twice.
        """
        sender = link.sender
        rebuilt = [(seq, f) for seq, f in sender.inflight.items() if len(f.datagram) > size]
        for seq, f in rebuilt:
            pieces = self._pieces_of(f)
            room = size - self._data_overhead
            parts: list = []
            msgs: list[OutMessage] = []
            rest: list[tuple[OutMessage, int, int]] = []
            carried = 0
            for msg, offset, length in pieces:
                take = -1
                if not rest and room > MAX_SEGMENT_HEADER_BYTES:
                    take = min(length, room - segment_header_bytes(msg.size, offset,
                                                                   min(length, room)))
                    if parts and take < min(length, MIN_PIECE_BYTES):
                        take = -1
                if take < 0 or (take == 0 and length):
                    rest.append((msg, offset, length))
                    continue
                room -= _put_piece(parts, msg, offset, take)
                msgs.append(msg)
                carried += take
                if take < length:
                    rest.append((msg, offset + take, length - take))
            body = b''.join(parts)
            datagram = self._data_datagram(seq, body)
            for msg in f.msg:
                msg.unacked -= 1
            for msg in msgs:
                msg.unacked += 1
            for msg, _offset, _length in rest:
                msg.unacked += 1
            link.leftover.extend(rest)
            at = DATA_HEADER_BYTES
            sender.rebuild(seq, datagram, carried, tuple(msgs), now,
                           body=body if self.auth.encrypts else
                           memoryview(datagram)[at:at + len(body)])
            self.counters['pmtu_rebuilt_datagrams'] += 1

    def _data_datagram(self, seq: int, body: bytes, ack: bytes = b'', extra: int = 0) -> bytes:
        """Return the sealed DATA datagram `seq` carrying `body` (`ack`, `extra` flags)."""
        flags = self._data_flags | FLAG_ACK | extra if ack else self._data_flags
        return self._short_datagram(flags, seq, ack + body)

    def _pieces_of(self, f) -> list[tuple[OutMessage, int, int]]:
        """Return (message, offset, length) of each piece an in-flight datagram carries."""
        # The segments without the ACK that may ride in front of them (f.body), or, sent
        # without one, the datagram's whole payload.
        payload = f.body
        if payload is None:
            plain = f.datagram
            if self.auth.encrypts:
                plain, _why = self.auth.open(plain)
            _header, payload, _tag = decode(plain, tag_bytes=self.auth.tag_bytes,
                                            authenticated=self.auth.enabled)
        segments = decode_segments(payload)
        return [(msg, seg.offset, len(seg.data)) for msg, seg in zip(f.msg, segments)]

    def _send_leftover(self, link: PeerLink, now: float, out: list, budget: int) -> int:
        """Send pieces cut off rebuilt datagrams in new datagrams (no message twice in one)."""
        sender = link.sender
        bucket = link.link_bucket
        leftover = link.leftover
        room_bytes = link.pmtu.size - self._data_overhead
        sent = 0
        while leftover and sent < budget and sender.room > 0 and bucket.can_send(now):
            parts: list = []
            msgs: list[OutMessage] = []
            ids: set[int] = set()
            room = room_bytes
            carried = 0
            while leftover and room > MAX_SEGMENT_HEADER_BYTES:
                msg, offset, length = leftover[0]
                if msg.msg_id in ids:
                    break
                take = min(length, room - segment_header_bytes(msg.size, offset,
                                                               min(length, room)))
                if parts and take < min(length, MIN_PIECE_BYTES):
                    break
                room -= _put_piece(parts, msg, offset, take)
                msgs.append(msg)
                ids.add(msg.msg_id)
                carried += take
                if take < length:
                    leftover[0] = (msg, offset + take, length - take)
                    msg.unacked += 1  # the piece is in this datagram and still waits too
                    break
                leftover.popleft()
            body = b''.join(parts)
            seq = sender.allocate()
            datagram = self._data_datagram(seq, body)
            sender.sent(seq, datagram, carried, tuple(msgs), now)
            out.append((datagram, link.addr))
            bucket.charge(len(datagram) + WIRE_OVERHEAD_BYTES)
            sent += 1
            self.counters['pmtu_leftover_datagrams'] += 1
        return sent

    def _send_latest(self, link: PeerLink, now: float, out: list, budget: int) -> int:
        """Send the waiting time-sensitive samples their buckets and the link allow, once."""
        slots = link.ts_slots
        expired = slots.expire(now)
        if expired:
            self.counters['ts_expired'] += expired
        # Only to a peer heard from (its epoch is echoed in every frame) and not paused.
        if not slots or not link.liveness.connected or link.paused or link.peer_epoch is None:
            return 0
        bucket = link.link_bucket
        flags = _TS_FLAGS_AUTH if self.auth.enabled else _TS_FLAGS_OPEN
        types = self.config.time_sensitive
        sent = 0
        for key in slots.keys():
            if sent >= budget or not bucket.can_send(now):
                break
            topic_bucket = link.ts_buckets[key[2]]
            if not topic_bucket.can_send(now):
                continue
            sample = slots.pop(key)
            age_ms = math.ceil(sample.age_s(now) * 1000)
            body = encode_ts_body(link.peer_epoch, sample.source_epoch, age_ms,
                                  math.ceil(sample.lifespan_s * 1000), sample.source,
                                  sample.destination, sample.topic, sample.data)
            link.ts_seq += 1
            datagram = self.auth.seal(HEADER.pack(
                MAGIC, VERSION, flags, self.wire_id, self.epoch, link.ts_seq,
                sample.number & 0xFFFFFFFF, 0, 1, types[sample.topic].type_id, len(body)) + body,
                implicit(self.epoch, link.ts_seq))
            out.append((datagram, link.addr))
            cost = len(datagram) + WIRE_OVERHEAD_BYTES
            topic_bucket.charge(cost)
            bucket.charge(cost)
            self.counters['ts_sent'] += 1
            self.counters['ts_sent_bytes'] += cost
            sent += 1
        return sent

    def _send_data(self, link: PeerLink, now: float, out: list, budget: int) -> int:
        sender = link.sender
        bucket = link.link_bucket
        addr = link.addr
        sent = 0
        if sender.inflight and sender.check_timeouts(now) and \
                now - link.liveness.last_heard >= sender.rto.rto:
            # Datagrams expired and the peer said nothing for a whole RTO: the link is dead
            # or gone quiet. Retransmitting into it only takes airtime; probes find it again.
            self._pause(link, 'silence', now)
            return 0
        pmtu = link.pmtu if link.pmtu.active else None
        if not link.has_unsent and sender.tail_probe(now):
            # Nothing new to send and the end of the last burst unacknowledged: probe it.
            self.counters['tail_probes'] += 1
        # Held below what the path carries on purpose: what leaves now says nothing of the
        # path's rate (a sample of it, taken after the slowdown, cut the rate again).
        sender.held = link.path is not None and link.path.slowed
        while sender.retx and sent < budget and bucket.can_send(now):
            f = sender.pop_retransmission(now)
            if f is None:
                break
            datagram = self._resend(link, f, now)
            out.append((datagram, addr))
            bucket.charge(len(datagram) + WIRE_OVERHEAD_BYTES)
            sent += 1
            if pmtu is not None:
                pmtu.data_lost(len(f.datagram))
        if sender.retx:
            return sent
        if link.leftover:
            sent += self._send_leftover(link, now, out, budget - sent)
            if link.leftover:
                return sent
        scheduler = link.scheduler
        backlog = link.backlog
        queues = link.queues
        room_bytes = link.pmtu.size - self._data_overhead
        encrypts = self.auth.encrypts
        # The grant (topic and allowance) outlives a datagram: a topic keeps its turn for up
        # to a quantum, as without packing; a datagram the link allowed is filled with what
        # is queued now (never waiting for more), each piece granted by the topics' buckets.
        grant = None
        queue: deque[OutMessage] | None = None
        allowance = 0.0
        while sent < budget and sender.room > 0 and bucket.can_send(now):
            parts: list = []
            charged: list = []  # (grant, segment bytes) of each piece
            msgs: list[OutMessage] = []
            # An ACK for the other direction rides in front of the segments.
            ack = self._piggyback(link, now, room_bytes - MAX_SEGMENT_HEADER_BYTES -
                                  MIN_PIECE_BYTES)
            room = room_bytes - len(ack)
            carried = 0
            while room > MAX_SEGMENT_HEADER_BYTES:
                if grant is None or allowance <= 0 or not queue:
                    grant = scheduler.grant(backlog, now, filling=bool(parts))
                    if grant is None:
                        break
                    queue = queues[grant.topic]
                    allowance = grant.max_bytes
                msg = queue[0]
                offset = msg.next_offset
                left = msg.size - offset
                take = min(left, room - segment_header_bytes(msg.size, offset, min(left, room)))
                if parts and take < min(left, MIN_PIECE_BYTES):
                    break
                cost = _put_piece(parts, msg, offset, take)
                room -= cost
                allowance -= cost
                scheduler.charge(grant, cost)
                charged.append((grant, cost))
                carried += take
                msg.next_offset = offset + take
                msg.unacked += 1
                msgs.append(msg)
                backlog[grant.topic] -= take if msg.size else 1
                if msg.next_offset < msg.size:
                    break  # the datagram is full
                msg.sent_all = True
                queue.popleft()
                if not queue:
                    backlog[grant.topic] = 0
            if not parts:
                break
            body = b''.join(parts)
            seq = sender.allocate()
            extra = self._acked_in_data(link) if ack else 0
            datagram = self._data_datagram(seq, body, ack, extra)
            # What a rebuilt retransmission repeats: a view of the segments in the datagram
            # (a copy when it is encrypted).
            at = DATA_HEADER_BYTES + len(ack)
            sender.sent(seq, datagram, carried, tuple(msgs), now,
                        body=body if encrypts else memoryview(datagram)[at:at + len(body)])
            out.append((datagram, addr))
            sent += 1
            # Each topic pays for its segments and its share (by segment bytes) of what the
            # datagram costs besides them: header, tag, IP and UDP.
            fixed = (len(datagram) + WIRE_OVERHEAD_BYTES - len(body)) / len(body)
            for piece_grant, cost in charged:
                share = fixed * cost
                scheduler.charge(piece_grant, share)
                if piece_grant is grant:
                    allowance -= share
        if sent < budget and sender.room > 0 and bucket.can_send(now):
            # Out of data (or of the topics' allowances) with the link's rate to spare.
            sender.mark_app_limited()
        return sent

    def _resend(self, link: PeerLink, f: InFlight, now: float) -> bytes:
        """
        Return the datagram a retransmission sends: its segments byte for byte, same seq.

        An ACK it carried is stale by now: it is rebuilt with the ACK pending now (if one is
        and it fits) or with none; otherwise the datagram goes again exactly as it was.
        """
        body = f.body
        if body is None:
            return f.datagram
        # A tail loss probe may well be a copy of what arrived, which the peer drops unread
        # (a replay, to its window): the ACK of the moment goes in a frame of its own.
        ack = b'' if f.probe else self._piggyback(
            link, now, link.pmtu.size - self._data_overhead - len(body))
        # The datagram carries an ACK when it is longer than header, segments and tag.
        carried = len(f.datagram) != DATA_HEADER_BYTES + len(body) + self.auth.overhead_bytes
        if not ack and not carried:
            return f.datagram
        extra = self._acked_in_data(link) if ack else 0
        datagram = self._data_datagram(f.seq, body, ack, extra)
        f.datagram = datagram
        if not self.auth.encrypts:
            at = DATA_HEADER_BYTES + len(ack)
            f.body = memoryview(datagram)[at:at + len(body)]
        return datagram

    def _pause(self, link: PeerLink, reason: str, now: float) -> None:
        if link.paused:
            return
        link.paused = reason
        link.liveness.suspect = True
        link.liveness.last_probe = -math.inf  # probe at once
        self.counters['send_paused_' + reason] += 1

    def send_too_big(self, addr: tuple, size: int, now: float) -> None:
        """
        Take a local EMSGSIZE towards `addr`: a datagram of `size` bytes cannot leave.

        With DF set (path MTU discovery) the local interface's MTU is below it: a probe of
        that size failed, or the link's size is too big now (it falls back and rebuilds).
        """
        for link in self.links.values():
            if link.addr == addr:
                pmtu = link.pmtu
                self.counters['pmtu_too_big'] += 1
                before = pmtu.size
                pmtu.too_big(size, now)
                self._size_changed(link, before, now)

    def send_failed(self, addr: tuple, error_name: str, now: float) -> None:
        """
        Take a local send error towards `addr` (ENETUNREACH and the like: no route, link down).

        Sending to that peer pauses at once; probes go on and the first word from the peer
        resumes it. Errors that say nothing about the link (a full buffer) are only counted
        by the transport.
        """
        if error_name not in LINK_ERRORS:
            return
        for link in self.links.values():
            if link.addr == addr:
                self._pause(link, 'send_error', now)

    def receive(self, datagram: bytes, now: float) -> None:
        """Take one datagram off the wire; every rejection increments a named counter."""
        counters = self.counters
        wire_bytes = len(datagram)
        if self.auth.encrypts:
            plain, why = self.auth.open(datagram)
            if plain is None:
                counters['drop_' + why] += 1
                return
            datagram = plain
        try:
            header, payload, _tag = decode(datagram, tag_bytes=self.auth.tag_bytes,
                                           authenticated=self.auth.enabled)
        except FramingError as error:
            counters['drop_' + error.counter] += 1
            return
        robot = self.peers.robot_of(header.sender_id)
        if robot is None:
            counters['drop_unknown_sender'] += 1
            return
        link = self.links.get(robot)
        if link is None:
            # Announced a moment ago: the table knows it, the engine not yet.
            counters['drop_unknown_sender'] += 1
            return
        frame = header.flags & FLAG_TYPE_MASK
        # The full epoch and seq (framing: the tag covers them); a DATA or ACK frame carries
        # the low 32 bits of an epoch, which must be the peer's current one as a PROBE gave it.
        epoch = header.epoch
        seq = header.seq
        if frame == _DATA or frame == _ACK:
            if link.peer_epoch is None or epoch != epoch_tag(link.peer_epoch):
                # A stale datagram, or a restarted peer whose first probe is still to come.
                counters['drop_unknown_epoch'] += 1
                return
            epoch = link.peer_epoch
            if frame == _DATA:
                window = link.receiver.window
                seq = expand_seq(seq, window.cum if window.started else 1)
        if frame == _ACK:
            # The control counter of the peer's current epoch (a PROBE carries it whole).
            seq = expand_seq(seq, link.control_window.highest + 1)
        if not self.auth.verify(datagram, implicit(epoch, seq)):
            counters['drop_bad_tag'] += 1
            return
        # Bodies are decoded whole before any state changes.
        ack: Ack | None = None
        try:
            if frame == _DATA:
                ack, segments = decode_data_payload(header, payload)
            elif frame == _ACK:
                ack = decode_ack_frame(payload)
            elif frame == _PROBE:
                probe = decode_probe(payload)
        except FramingError as error:
            counters['drop_' + error.counter] += 1
            return
        if frame == _TS:
            try:
                body = decode_ts_body(payload)
            except FramingError:
                counters['drop_ts_malformed'] += 1
                return
        if link.peer_epoch is None or epoch > link.peer_epoch:
            self._new_peer_epoch(link, epoch, now)
        elif epoch < link.peer_epoch:
            counters['drop_stale_epoch'] += 1
            return
        if frame == _TS:
            self._receive_latest(link, seq, header.msg_id, header.topic_id, body,
                                 now)
            return
        if frame == _DATA:
            if not link.receiver.window.started:
                # No session yet: only a probe echoing our epoch may start one. Ask for it,
                # with a probe too: the sender may lack our epoch, which our ACKs do not
                # tell (their tag is of an epoch it does not know yet).
                counters['drop_no_session'] += 1
                link.want_probe = True
                link.receiver.ack_now()
                self._heard(link, now)
                return
            verdict = link.receiver.on_data(seq, now)
            if verdict is not Verdict.ACCEPT:
                counters['drop_replayed' if verdict is Verdict.DUPLICATE else
                         'drop_too_old' if verdict is Verdict.TOO_OLD else 'drop_ahead'] += 1
                if verdict is Verdict.DUPLICATE:
                    # A copy of what arrived (a tail loss probe, a needless retransmission):
                    # its sender lacks our ACK, so one goes soon (TCP's duplicate ACK).
                    link.receiver.ack_now()
                return
            self._heard(link, now)
            if ack is not None:
                # Taken with the datagram that carried it, so once (a replay is refused above).
                self._take_ack(link, ack, now, names_lost=bool(header.flags & FLAG_NAMES_LOST))
            add = link.reassembler.add
            for seg in segments:
                outcome, message = add(seg.msg_id, seg.offset, seg.total, seg.topic_id,
                                       seg.flags, seg.data, now)
                if outcome is Outcome.COMPLETE:
                    assert message is not None
                    try:
                        # A definition it carries is recorded before it is delivered.
                        names, at = link.names_in.read(message.data)
                    except NamesError as error:
                        counters['drop_' + error.counter] += 1
                        if isinstance(error, UnknownNameError):
                            # Tell the sender (names-lost flag) soon, in a few ACKs.
                            link.names_lost_acks = NAMES_LOST_ACKS
                            link.receiver.ack_now()
                        continue
                    flags = message.flags
                    self.delivered.append(Delivery(
                        robot, message.topic_id,
                        Channel.ACK if flags & SEG_CHANNEL else Channel.ENVELOPE,
                        flags & SEG_CODEC_MASK, message.data[at:], names))
                    counters['messages_delivered'] += 1
                elif outcome is not Outcome.PENDING:
                    counters['drop_chunk_' + outcome.name.lower()] += 1
            return
        if link.control_window.accept(seq) is not Verdict.ACCEPT:
            counters['drop_replayed_control'] += 1
            return
        if frame == _ACK:
            assert ack is not None
            self._heard(link, now)
            self._take_ack(link, ack, now, names_lost=bool(header.flags & FLAG_NAMES_LOST))
        elif probe.probe_id or probe.ack_id:
            self._receive_path_mtu(link, probe, wire_bytes, now)
        else:
            if probe.echo == self.epoch:
                link.receiver.window.advance_to(probe.base)
            else:
                counters['probes_without_echo'] += 1
                # The peer lacks our epoch: only a PROBE carries it whole (our ACKs carry
                # its tag, which the peer cannot tell from a stale one's), so one goes.
                link.want_probe = True
            link.receiver.ack_now()
            self._heard(link, now)
            counters['probes_received'] += 1

    def _receive_path_mtu(self, link: PeerLink, probe: ProbeBody, wire_bytes: int,
                          now: float) -> None:
        """Take a path MTU probe (acknowledged at the next poll) or an acknowledgement."""
        if probe.echo == self.epoch:
            link.receiver.window.advance_to(probe.base)  # as any probe says
        self._heard(link, now)
        if probe.probe_id:
            link.pmtu_reply = (probe.probe_id, wire_bytes)
            self.counters['pmtu_probes_received'] += 1
        if probe.ack_id:
            pmtu = link.pmtu
            before = pmtu.size
            if pmtu.acked(probe.ack_id, probe.ack_size, now):
                self.counters['pmtu_probes_acked'] += 1
            else:
                self.counters['pmtu_acks_ignored'] += 1
            self._size_changed(link, before, now)

    def _receive_latest(self, link: PeerLink, seq: int, number: int, type_id: int,
                        body: TsBody, now: float) -> None:
        counters = self.counters
        if body.hop_epoch != self.epoch:
            # Sent to an earlier start of this bridge (or recorded then and replayed).
            counters['drop_ts_wrong_epoch'] += 1
            return
        verdict = link.ts_window.accept(seq)
        if verdict is not Verdict.ACCEPT:
            counters[_TS_VERDICT_COUNTERS.get(verdict, 'drop_ts_too_old')] += 1
            return
        self._heard(link, now)
        topic = self.config.time_sensitive.get(body.topic)
        if topic is None:
            counters['drop_ts_unknown_topic'] += 1
            return
        if type_id != topic.type_id:
            counters['drop_ts_type_mismatch'] += 1
            return
        if body.age_ms > body.lifespan_ms:
            counters['ts_expired_on_arrival'] += 1
            return
        sample = Sample(source=body.source, destination=body.destination, topic=body.topic,
                        source_epoch=body.source_epoch, number=number, data=bytes(body.data),
                        taken_at=now - body.age_ms / 1000,
                        lifespan_s=body.lifespan_ms / 1000, via=link.peer.robot_id)
        if not self.ts_fresh.accept(sample.key, sample.order):
            counters['ts_stale'] += 1
            return
        put = self.ts_arrived.put(sample)
        if put is Put.FULL:
            counters['drop_ts_arrivals_full'] += 1
            return
        if put is Put.SUPERSEDED:
            counters['ts_superseded_unpublished'] += 1
        counters['ts_received'] += 1
        self.ts_arrivals += 1

    def _heard(self, link: PeerLink, now: float) -> None:
        came_up = link.liveness.heard(now)
        if came_up:
            self.counters['link_up'] += 1
            link.reassembler.restart_clocks(now)
        if came_up or link.paused:
            # After an outage, everything unacknowledged goes again at the first ACK (resync);
            # after a pause for one RTO of silence (often a receiver that was busy) the
            # timers restart and only what the next ACKs still miss is retransmitted.
            resync = came_up or link.paused == 'send_error'
            if link.paused:
                self.counters['send_resumed_after_' + link.paused] += 1
                link.paused = ''
                link.liveness.suspect = False
            link.sender.rto.clear_backoff()
            if link.path is not None:
                link.path.restart(now)
                # A slowdown the restart ended gives its rate back to the bucket too (else
                # the link sent at a quarter of the estimate until the estimate next moved).
                link.apply_rate()
            if link.sender.inflight:
                link.sender.reset_timers(now)
                link.resync = link.resync or resync
                link.want_probe = True

    def _take_ack(self, link: PeerLink, ack: Ack, now: float, *,
                  names_lost: bool = False) -> None:
        if link.probe_answered(now) is not None:
            self.counters['rtt_from_probe'] += 1
        if ack.epoch_tag != epoch_tag(self.epoch) or ack.cum == 0:
            # The peer has no session for our stream (it restarted or missed our probe).
            self.counters['acks_without_session'] += 1
            link.want_probe = True
            link.session_ok = False
            return
        link.session_ok = True
        self._on_ack(link, ack.cum, ack.mask, ack.delay_s, now)
        if names_lost:
            self._names_lost(link)

    def _names_lost(self, link: PeerLink) -> None:
        """
        Send every name in full again: the peer lacks a definition we took as known.

        The indexes stay (a definition never changes meaning within a session); queued
        messages not yet started are rewritten in full form.
        """
        self.counters['names_lost_received'] += 1
        names = link.names_out
        names.unconfirm()
        for topic, queue in link.queues.items():
            for msg in queue:
                if msg.next_offset == 0 and msg.short:
                    before = msg.size
                    msg.encode(names)
                    link.queued_bytes += msg.size - before
                    link.backlog[topic] += msg.size - before

    def _on_ack(self, link: PeerLink, cum: int, mask: int, ack_delay: float,
                now: float) -> None:
        newly = link.sender.on_ack(cum, mask, now, ack_delay)
        link.on_ack_measured(now)
        acked = 0
        largest = 0  # the largest datagram acknowledged: that size crosses (pmtu.py)
        for f in newly:
            acked += f.size
            if len(f.datagram) > largest:
                largest = len(f.datagram)
            for msg in f.msg:
                msg.unacked -= 1
                if msg.unacked == 0 and msg.sent_all:
                    self.counters['messages_acked'] += 1
                    if msg.defines is not None:
                        # The peer completed it, so it holds the definition: short form now.
                        link.names_out.confirm(msg.defines)
        link.queued_bytes -= acked
        link.acked_bytes += acked
        if largest and link.pmtu.active:
            link.pmtu.data_delivered(largest)
        if link.resync:
            link.resync = False
            requeued = link.sender.requeue_unacked(now)
            link.outage_retx += requeued
            self.counters['resync_retransmissions'] += requeued

    def _new_peer_epoch(self, link: PeerLink, epoch: int, now: float) -> None:
        restarted = link.peer_epoch is not None
        link.peer_epoch = epoch
        link.session_ok = False
        link.want_probe = True
        link.reset_receive()
        if not restarted:
            return
        self.counters['peer_restarts'] += 1
        dropped = link.sender.abandon()
        requeue: dict[int, OutMessage] = {}
        for f in dropped:
            for msg in f.msg:
                if msg.unacked > 0:
                    requeue[id(msg)] = msg
        for msg, _offset, _length in link.leftover:
            if msg.unacked > 0:
                requeue[id(msg)] = msg
        link.leftover.clear()
        # The peer lost every partial message: send them again whole, with fresh ids.
        for queue in link.queues.values():
            for msg in queue:
                requeue.pop(id(msg), None)
        for msg in sorted(requeue.values(), key=lambda m: m.msg_id, reverse=True):
            queue = link.queues.setdefault(msg.topic, deque())
            link.backlog.setdefault(msg.topic, 0)
            queue.appendleft(msg)
        link.queued_bytes = 0
        # The peer's name dictionary went with its state: every message defines afresh.
        link.names_out.reset()
        for topic, queue in link.queues.items():
            total = 0
            for msg in queue:
                msg.restart()
                msg.encode(link.names_out)
                msg.msg_id = link.next_msg_id
                link.next_msg_id += 1
                total += msg.size if msg.size else 1
                link.queued_bytes += msg.size
            link.backlog[topic] = total
        self.counters['messages_resent_after_peer_restart'] += len(requeue)
        link.want_probe = True

    def expire(self, now: float) -> None:
        """
        Free timed-out partial messages of reachable peers.

        An outage stops the clock (restarted when the peer is heard again): the missing chunks
        are still in the sender's window and come once the link is back, while chunks already
        acknowledged would never come again.
        A peer that never returns keeps at most max_partial_bytes; a restart frees them.
        """
        for link in self.links.values():
            if not link.liveness.connected:
                continue
            freed = link.reassembler.expire(now)
            if freed:
                self.counters['drop_partial_timeout'] += freed

    def next_deadline(self, now: float) -> float:
        """Return the earliest time `poll` has something to do."""
        deadline = math.inf
        for link in self.links.values():
            deadline = min(deadline, link.receiver.ack_due, link.liveness.next_event())
            if link.ts_slots:
                deadline = min(deadline, self._latest_deadline(link, now))
            if link.peer_epoch is not None and not link.session_ok and link.queued_bytes > 0:
                deadline = min(deadline, link.liveness.last_probe +
                               link.liveness.unreachable_probe_s)
            if link.pmtu_reply is not None:
                deadline = now
            if not (link.liveness.connected and link.session_ok):
                continue
            if link.pmtu.active:
                deadline = min(deadline, link.pmtu.next_event(now, link.liveness.last_heard))
            if link.paused:
                continue
            sender = link.sender
            unsent = link.has_unsent
            if sender.retx or (sender.room > 0 and unsent):
                wait = link.link_bucket.time_until_positive(now)
                if not sender.retx and not link.leftover:
                    wait = max(wait, link.scheduler.next_ready(link.backlog, now))
                deadline = min(deadline, now + wait)
            if sender.inflight:
                deadline = min(deadline, sender.next_timeout())
                if not unsent:
                    deadline = min(deadline, sender.tail_probe_at())
        return deadline

    def _latest_deadline(self, link: PeerLink, now: float) -> float:
        slots = link.ts_slots
        deadline = slots.next_expiry()
        if link.liveness.connected and not link.paused and link.peer_epoch is not None:
            topic_wait = min(link.ts_buckets[key[2]].time_until_positive(now)
                             for key in slots.keys())
            deadline = min(deadline, now + max(topic_wait,
                                               link.link_bucket.time_until_positive(now)))
        return deadline

    def stats(self, now: float, *, smooth: bool = True) -> list[LinkStats]:
        """Return per-peer link figures, updating the smoothed goodput and loss if `smooth`."""
        out = []
        for link in self.links.values():
            size = link.pmtu.size
            out.append(replace(link.stats(now, self._efficiency(link), smooth=smooth),
                               datagram_bytes=size, pmtu_state=link.pmtu.state.value))
        return out

    def link_views(self) -> dict[str, LinkView]:
        """Return per peer what status_trigger compares, without building every figure."""
        return {peer: link.view(self._efficiency(link)) for peer, link in self.links.items()}

    def _efficiency(self, link: PeerLink) -> float:
        """Return a full datagram's message bytes per wire byte at the link's size now."""
        size = link.pmtu.size
        room = size - self._data_overhead
        payload = room - segment_header_bytes(1 << 16, 1 << 16, room)  # a typical header
        return payload / (size + WIRE_OVERHEAD_BYTES)
