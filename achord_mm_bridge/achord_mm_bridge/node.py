"""
rclpy shell of the MM bridge: parameters -> config, topics <-> the transport thread.

Subscribes achord/outbox (Envelope) and achord/ack_out (Ack) as serialized bytes and hands
them to the transport for the robot named in `destination`; publishes what arrives for this
robot on achord/inbox and achord/ack_in, still serialized. Time-sensitive topics it carries
itself: it reads each one (best effort, keep last 1) and hands every sample to the
transport's latest-wins slot towards each destination; samples that arrive for this robot
are republished on `remote_topic` ({source}/{topic}), those for another robot relayed.
Publishes link_status and /diagnostics every status_period_s (link_status also early, at most
every status_min_interval_s, when a link comes up, goes down or its rate moves a lot:
status_trigger.py), and announces itself on /achord/peers.
"""

from __future__ import annotations

from collections import Counter
import errno
import functools
import itertools
import time

from achord_common import qos
from achord_common.data_classes import DataClass
from achord_common.entrypoint import run_node
from achord_common.health import CounterWatch, Level, ProgressWatch, Rule
from achord_common.link_status_auth import LinkStatusSigner
from achord_common.param_spec import ParameterError
from achord_common.params import accept_tunable, declare_all
from achord_common.team_key import require_key
from achord_common.type_loader import load_topic_type
from achord_msgs.msg import Ack, Envelope, LinkStatus, PeerAnnouncement
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from achord_mm_bridge import codecs
from achord_mm_bridge.aead import AeadSealer
from achord_mm_bridge.auth import Authenticator
from achord_mm_bridge import compact_messages
from achord_mm_bridge.compact_messages import CdrError, Route
from achord_mm_bridge.config import (ACK_TOPIC, BASE_SPECS, BridgeConfig, build_config,
                                     peer_specs, ROBOT_ID, TimeSensitiveConfig, topic_specs)
from achord_mm_bridge.convert import to_diagnostics, to_link_status
from achord_mm_bridge.engine import Delivery, Engine, SubmitResult
from achord_mm_bridge.framing import Channel
from achord_mm_bridge.latest_slot import Sample
from achord_mm_bridge.peer_link import LinkStats
from achord_mm_bridge.peers import Change, PeerError, PeerTable
from achord_mm_bridge.status_trigger import link_views, StatusTrigger
from achord_mm_bridge.transport import resolve_udp, Transport

LOG_THROTTLE_S = 10.0
# Counters whose growth raises the level (achord_common.health); the first match wins.
HEALTH_RULES = (
    Rule('drop_bad_tag', Level.ERROR,
         'datagrams with a bad tag (a wrong key, forged, cut or padded)'),
    Rule('socket_thread_died', Level.ERROR, 'socket thread died'),
    Rule('drop_internal_error', Level.ERROR, 'datagrams that raised an internal error'),
    Rule('drop_replayed', Level.WARN, 'replayed datagrams'),
    Rule('drop_unknown_sender', Level.WARN, 'datagrams from unknown senders'),
    Rule('drop_stale_epoch', Level.WARN, 'datagrams of a stale session epoch'),
    Rule('drop_unknown_epoch', Level.WARN,
         'datagrams tagged with an epoch not the peer\'s current one (stale, or a restart)'),
    Rule('drop_*', Level.WARN),
    Rule('socket_error_*', Level.WARN),
    Rule('send_error_*', Level.WARN),
    Rule('pmtu_base_too_big', Level.WARN,
         'the local MTU is below datagram_bytes: datagrams are fragmented (lower it)'),
    Rule('pmtu_dont_fragment_stuck', Level.ERROR,
         'the local MTU is below datagram_bytes and DF could not be cleared'),
)


class BridgeNode(Node):
    """One robot's MM bridge."""

    def __init__(self, **kwargs) -> None:
        super().__init__('mm_bridge', **kwargs)
        values = declare_all(self, BASE_SPECS)
        specs = list(BASE_SPECS)
        # Each entry declared once: a repeated one is build_config's error, naming the list.
        for peer_id in dict.fromkeys(values['peer_ids']):
            values.update(declare_all(self, peer_specs(peer_id)))
            specs += peer_specs(peer_id)
        for name in dict.fromkeys(values['topic_names']):
            values.update(declare_all(self, topic_specs(name)))
            specs += topic_specs(name)
        self.config: BridgeConfig = build_config(values, epoch=time.time_ns())
        cfg = self.config
        #: Largest message this bridge carries (entrypoint.check_message_limits).
        self.carries_up_to_bytes = cfg.max_message_bytes
        keys = require_key({'key_file': cfg.key_file,
                            'previous_key_file': cfg.previous_key_file,
                            'allow_unauthenticated': cfg.allow_unauthenticated},
                           what='datagrams between bridges')
        # Every link_status is numbered and (with a key) tagged: the reporter acts on it.
        self._status_signer = LinkStatusSigner(keys, epoch=cfg.engine.epoch)
        if cfg.datagram_security == 'aead':
            assert keys.current is not None  # build_config refuses aead without key_file
            self.auth: Authenticator | AeadSealer = AeadSealer(
                keys.current, previous=keys.previous, cipher=cfg.aead_cipher)
        else:
            self.auth = Authenticator(keys.current, previous=keys.previous)
        try:
            self.peers = PeerTable(cfg.robot_id, list(cfg.peers),
                                   default_rate_bytes_per_s=cfg.default_rate_bytes_per_s,
                                   accept_announced=cfg.accept_announced_peers)
        except PeerError as error:
            raise ParameterError(f"parameter 'peer_ids': {error}") from None
        # Each configured host resolved once, here, where a failure can name its parameter;
        # the engine takes these (a later lookup, e.g. of a moved peer, resolves afresh).
        resolved: dict[tuple[str, int], tuple[str, int]] = {}
        for peer in cfg.peers:
            try:
                resolved[(peer.host, peer.port)] = resolve_udp(peer.host, peer.port)
            except OSError as error:
                raise ParameterError(
                    f"parameter 'peers.{peer.robot_id}.host' = {peer.host!r} does not "
                    f'resolve: {error.strerror or error}') from None

        def resolve(host: str, port: int) -> tuple[str, int]:
            return resolved.pop((host, port), None) or resolve_udp(host, port)

        engine = Engine(cfg.engine, self.peers, self.auth, time.monotonic(), resolve=resolve)
        self.counters: Counter[str] = Counter()
        self._logged: set[str] = set()
        self._wake = self.create_guard_condition(self._on_deliveries)
        try:
            self.transport = Transport(engine, bind_host=cfg.bind_host, bind_port=cfg.bind_port,
                                       max_deliveries=cfg.max_deliveries,
                                       socket_buffer_bytes=cfg.socket_buffer_bytes,
                                       on_delivery=self._wake.trigger)
        except OSError as error:
            # Not this host's address (EADDRNOTAVAIL), or the port is taken or not allowed.
            name, value = (('bind_host', cfg.bind_host) if error.errno == errno.EADDRNOTAVAIL
                           else ('bind_port', cfg.bind_port))
            raise ParameterError(
                f"parameter '{name}' = {value!r}: cannot bind "
                f'{cfg.bind_host}:{cfg.bind_port} ({error.strerror})') from None
        if not keys.enabled:
            self.get_logger().warning(
                'allow_unauthenticated is true and there is no key_file: datagrams are NOT '
                'authenticated; anyone who can reach port '
                f'{self.transport.address[1]} can inject data')
        opts = qos.overriding_options()  # a deployment may tune any endpoint in YAML
        self.inbox = self.create_publisher(Envelope, 'achord/inbox', qos.TRANSPORT,
                                           qos_overriding_options=opts)
        self.ack_in = self.create_publisher(Ack, 'achord/ack_in', qos.TRANSPORT,
                                            qos_overriding_options=opts)
        self.link_status = self.create_publisher(LinkStatus, 'link_status', qos.STATUS,
                                                 qos_overriding_options=opts)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', qos.STATUS)
        self.announcements = self.create_publisher(PeerAnnouncement, '/achord/peers',
                                                   qos.TRANSPORT)
        self.create_subscription(Envelope, 'achord/outbox', self._on_outbox, qos.TRANSPORT,
                                 raw=True, qos_overriding_options=opts)
        self.create_subscription(Ack, 'achord/ack_out', self._on_ack_out, qos.TRANSPORT,
                                 raw=True, qos_overriding_options=opts)
        self.create_subscription(PeerAnnouncement, '/achord/peers', self._on_announcement,
                                 qos.TRANSPORT)
        self._time_sensitive_endpoints(opts)
        self._counter_watch = CounterWatch(HEALTH_RULES, quiet_s=cfg.diagnostics_quiet_s)
        self._progress_watch = ProgressWatch(stranded_after_s=cfg.diagnostics_stranded_after_s)
        self.create_timer(cfg.status_period_s, self._publish_status)
        # Between periodic reports, one goes out early when the reporter's pacing would lag.
        self._status_trigger = StatusTrigger(cfg.status_min_interval_s)
        if cfg.status_min_interval_s > 0:
            self.create_timer(cfg.status_min_interval_s, self._publish_status_if_due)
        if cfg.announce_period_s > 0 and cfg.announce_host:
            self.create_timer(cfg.announce_period_s, self._announce)
        accept_tunable(self, specs,
                       lambda v: build_config(v, epoch=self.config.engine.epoch), self._retune)
        self.transport.start()
        if self.transport.path_mtu_discovery:
            self.get_logger().info(
                f'path MTU discovery on: datagrams of {cfg.engine.datagram_bytes} bytes, '
                f'raised per peer up to {cfg.engine.max_datagram_bytes} by probes (DF set)')
        elif self.transport.pmtu_note:
            self.get_logger().info(
                f'path MTU discovery off ({self.transport.pmtu_note}): datagrams stay at '
                f'datagram_bytes = {cfg.engine.datagram_bytes}')
        host, port = self.transport.address
        self.get_logger().info(
            f"bridge '{cfg.robot_id}' on {host}:{port}"
            + (' (bind_port 0: a free port)' if cfg.bind_port == 0 else '') + ', peers: '
            f"{', '.join(p.robot_id for p in cfg.peers) or 'none yet'}, "
            f"authentication {'on' if self.auth.enabled else 'OFF'}"
            + (f', encrypted ({cfg.aead_cipher})' if self.auth.encrypts else ''))

    # -- outgoing ---------------------------------------------------------------------------

    def _on_outbox(self, data: bytes) -> None:
        try:
            route, names, data = compact_messages.compact(data, is_ack=False)
        except CdrError as error:
            self._drop('outbox_malformed', f'malformed Envelope on achord/outbox: {error}')
            return
        codec = codecs.CODEC_NONE
        if route.codec == codecs.CODEC_NONE:
            codec, data = codecs.compress(self.config.codec_for(route.topic), data)
        self._submit(route.destination, route.topic, data, Channel.ENVELOPE, codec,
                     _priority(route.data_class), names)

    def _on_ack_out(self, data: bytes) -> None:
        try:
            route, names, data = compact_messages.compact(data, is_ack=True)
        except CdrError as error:
            self._drop('ack_out_malformed', f'malformed Ack on achord/ack_out: {error}')
            return
        self._submit(route.destination, ACK_TOPIC, data, Channel.ACK, codecs.CODEC_NONE, None,
                     names)

    def _submit(self, destination: str, topic: str, data: bytes, channel: Channel, codec: int,
                priority: int | None, names: tuple[str, ...]) -> SubmitResult:
        result = self.transport.send(self.config.next_hop(destination), topic, data,
                                     channel=channel, codec=codec, priority=priority,
                                     names=names)
        if result is SubmitResult.QUEUED:
            self.counters['sent_' + channel.name.lower()] += 1
        elif result is SubmitResult.UNKNOWN_PEER:
            self._drop('unknown_destination', f"no peer '{destination}': dropping its "
                       'messages (add it to peer_ids or let it announce itself)',
                       once_key='dest:' + destination)
        elif result is SubmitResult.FULL:
            # Per topic, so that /diagnostics names what is dropped, not only where to; topic
            # names off DDS are not trusted to name counters (one key for the unconfigured).
            named = topic if topic in self.config.topic_codecs or topic == ACK_TOPIC \
                else 'unconfigured'
            self._drop(f'queue_full.{named}', f"queue towards '{destination}' is full: a "
                       f"message on '{topic}' dropped; the reporter will resend "
                       '(link_status.queued_bytes says how much waits)')
        elif result is SubmitResult.BAD_NAMES:
            self._drop('bad_names', f"a message for '{destination}' on '{topic[:80]}' has a "
                       'name over 4096 bytes (UTF-8); refused')
        else:
            self.counters['drop_too_large'] += 1
            self.get_logger().error(
                f"message of {len(data)} bytes for '{destination}' on '{topic}' exceeds "
                f'max_message_bytes = {self.config.max_message_bytes} (plus margin); refused '
                "(the data_reporter's max_message_bytes must not exceed the bridge's)",
                throttle_duration_sec=LOG_THROTTLE_S)
        return result

    def _time_sensitive_endpoints(self, opts) -> None:
        """Load every time-sensitive type; read those this robot sends (best effort, raw)."""
        self._ts_topics = {t.name: t for t in self.config.time_sensitive}
        self._ts_types = {}
        self._ts_profiles = {}
        self._ts_numbers = {name: itertools.count(1) for name in self._ts_topics}
        self._ts_publishers: dict[tuple[str, str], object] = {}
        self._ts_opts = opts
        for topic in self.config.time_sensitive:
            self._ts_types[topic.name] = load_topic_type(topic.name, topic.type_name)
            self._ts_profiles[topic.name] = qos.profile_for(
                DataClass.TIME_SENSITIVE, {'lifespan_s': topic.lifespan_s})
            if topic.destinations:
                self.create_subscription(
                    self._ts_types[topic.name], topic.local_topic,
                    functools.partial(self._on_time_sensitive, topic),
                    self._ts_profiles[topic.name], raw=True, qos_overriding_options=opts)

    def _on_time_sensitive(self, topic: TimeSensitiveConfig, data: bytes) -> None:
        now = self.transport.clock()
        number = next(self._ts_numbers[topic.name])
        for destination in topic.destinations:
            sample = Sample(source=self.config.robot_id, destination=destination,
                            topic=topic.name, source_epoch=self.config.engine.epoch,
                            number=number, data=data, taken_at=now,
                            lifespan_s=topic.lifespan_s)
            self._submit_latest(self.config.next_hop(destination), sample)

    def _submit_latest(self, peer: str, sample: Sample) -> SubmitResult:
        result = self.transport.send_latest(peer, sample)
        if result is SubmitResult.UNKNOWN_PEER:
            self._drop('ts_unknown_destination', f"no peer '{sample.destination}': dropping "
                       f"its '{sample.topic}' samples", once_key='dest:' + sample.destination)
        elif result is SubmitResult.TOO_LARGE:
            self._drop('ts_too_large', f"a '{sample.topic}' sample of {len(sample.data)} "
                       'bytes does not fit one datagram (time-sensitive samples are never '
                       f'chunked): at most {self.transport.engine.ts_room_bytes(sample)} bytes '
                       'with datagram_bytes = '
                       f'{self.config.engine.datagram_bytes}', once_key='ts:' + sample.topic)
        elif result is not SubmitResult.QUEUED:
            self._drop('ts_' + result.value, f"time-sensitive '{sample.topic}' towards "
                       f"'{peer}': {result.value}")
        return result

    def _on_latest(self, sample: Sample) -> None:
        if sample.destination != self.config.robot_id:
            if self._relays_to(sample.destination, sample.via, 'ts_not_for_me'):
                if self._submit_latest(sample.destination, sample) is SubmitResult.QUEUED:
                    self.counters['ts_relayed'] += 1
            return
        if not ROBOT_ID.match(sample.source):
            self._drop('ts_bad_source', f"'{sample.via}' sent a sample from "
                       f'{sample.source!r}, which is not a robot id')
            return
        key = (sample.source, sample.topic)
        publisher = self._ts_publishers.get(key)
        if publisher is None:
            topic = self._ts_topics[sample.topic]
            publisher = self._ts_publishers[key] = self.create_publisher(
                self._ts_types[topic.name], topic.republish_name(sample.source),
                self._ts_profiles[topic.name], qos_overriding_options=self._ts_opts)
        publisher.publish(sample.data)
        self.counters['ts_published'] += 1

    # -- incoming ---------------------------------------------------------------------------

    def _on_deliveries(self) -> None:
        limit = self.config.engine.max_message_bytes
        for delivery in self.transport.take_deliveries():
            try:
                data = codecs.decompress(delivery.codec, delivery.data, max_bytes=limit)
            except codecs.CodecError as error:
                self._drop('inbound_codec_error', f"from '{delivery.peer}': {error}")
                continue
            is_ack = delivery.channel is Channel.ACK
            try:
                values = compact_messages.fields(data, is_ack=is_ack, names=delivery.names)
                route = compact_messages.route(values)
                if route.destination != self.config.robot_id:
                    self._relay(delivery, route)
                    continue
                data = compact_messages.expand(values, is_ack=is_ack)
            except CdrError as error:
                self._drop('inbound_malformed', f"from '{delivery.peer}': {error}")
                continue
            if is_ack:
                self.ack_in.publish(data)
                self.counters['received_ack'] += 1
            else:
                self.inbox.publish(data)
                self.counters['received_envelope'] += 1
        for sample in self.transport.take_latest():
            self._on_latest(sample)

    def _relays_to(self, destination: str, came_from: str, counter: str) -> bool:
        """Say whether this bridge relays to `destination` (counted drop if not)."""
        # One hop only: to a direct peer, never back where it came from (no loops).
        direct = destination not in self.config.routes and self.peers.get(destination)
        if self.config.relay and direct and destination != came_from:
            return True
        self._drop(counter, f"'{came_from}' sent data for '{destination}', which this "
                   'bridge does not relay to', once_key='relay:' + destination)
        return False

    def _relay(self, delivery: Delivery, route: Route) -> None:
        destination = route.destination
        if not self._relays_to(destination, delivery.peer, 'inbound_not_for_me'):
            return
        is_ack = delivery.channel is Channel.ACK
        result = self.transport.send(destination, ACK_TOPIC if is_ack else route.topic,
                                     delivery.data, channel=delivery.channel,
                                     codec=delivery.codec,
                                     priority=None if is_ack else _priority(route.data_class),
                                     names=delivery.names)
        if result is SubmitResult.QUEUED:
            self.counters['relayed_' + delivery.channel.name.lower()] += 1
        else:
            self._drop('relay_' + result.value, f"could not relay to '{destination}': "
                       f'{result.value}')

    # -- peers and status -------------------------------------------------------------------

    def _retune(self, config: BridgeConfig) -> None:
        """Apply link budgets and topic shares changed through the parameter services."""
        for peer in config.peers:
            updated = self.peers.set_rate(peer.robot_id, peer.rate_bytes_per_s)
            if updated is None:
                continue
            self.transport.update_peer(updated)
            self.get_logger().info(f"retuned: the budget towards '{peer.robot_id}' is "
                                   f'{peer.rate_bytes_per_s:.0f} B/s')
        old, new = self.config.engine, config.engine
        if (old.allocations, old.time_sensitive) != (new.allocations, new.time_sensitive):
            self.transport.set_topic_rates(new.allocations, new.time_sensitive)
            shares = {**{t: a.rate_bytes_per_s for t, a in new.allocations.items()},
                      **{t: s.rate_bytes_per_s for t, s in new.time_sensitive.items()}}
            self.get_logger().info('retuned: topic shares ' + ', '.join(
                f'{t} {rate:.0f} B/s' for t, rate in sorted(shares.items())))
        self.config = config

    def _announce(self) -> None:
        self.announcements.publish(PeerAnnouncement(
            robot=self.config.robot_id, host=self.config.announce_host,
            port=self.transport.address[1], epoch=self.config.engine.epoch))

    def _on_announcement(self, msg: PeerAnnouncement) -> None:
        change = self.peers.announce(msg.robot, msg.host, msg.port)
        if change in (Change.ADDED, Change.MOVED):
            peer = self.peers.get(msg.robot)
            assert peer is not None
            try:
                self.transport.update_peer(peer)
            except OSError as error:
                self._drop('announcement_unresolvable', f"peer '{msg.robot}' announced "
                           f"'{msg.host}', which does not resolve: {error}")
                return
            self.counters['peers_' + change.value] += 1
            self.get_logger().info(f"peer '{msg.robot}' {change.value}: {msg.host}:{msg.port}")
        elif change is Change.IGNORED:
            self.counters['announcements_ignored'] += 1

    def _send_link_status(self, links: list[LinkStats], now: float) -> Time:
        stamp = self.get_clock().now().to_msg()
        status = to_link_status(self.config.robot_id, links, stamp,
                                max_message_bytes=self.carries_up_to_bytes)
        self._status_signer.sign(status)
        self.link_status.publish(status)
        self._status_trigger.sent(now, link_views(links))
        return stamp

    def _publish_status_if_due(self) -> None:
        # Only up and rate per peer to decide; every figure only for a report that goes out.
        views = self.transport.link_views()
        now = time.monotonic()
        if self._status_trigger.due(now, views):
            self.counters['link_status_early'] += 1
            self._send_link_status(self.transport.link_stats(), now)

    def _publish_status(self) -> None:
        links, counters = self.transport.stats()
        counters.update(self.counters)
        if self.auth.verified_with_previous:
            counters['verified_with_previous_key'] = self.auth.verified_with_previous
        now = time.monotonic()
        stamp = self._send_link_status(links, now)
        problems = self._counter_watch.update(counters, now)
        # Progress per peer: a link stuck while another one moves is still stranded.
        problems += self._progress_watch.update(
            {link.peer: (link.queued_bytes, link.connected, link.acked_bytes)
             for link in links}, now)
        self.diagnostics.publish(to_diagnostics(
            f'{self.get_fully_qualified_name()}', self.config.robot_id, links, counters, stamp,
            authenticated=self.auth.enabled, problems=problems,
            address='%s:%d' % self.transport.address,
            security=(self.config.aead_cipher if self.auth.encrypts else
                      'hmac' if self.auth.enabled else 'none'),
            warn_loss=self.config.warn_loss, warn_retx_per_new=self.config.warn_retx_per_new))
        if self.transport.error is not None:
            self.get_logger().error(
                f'socket thread stopped: {self.transport.error!r}',
                throttle_duration_sec=LOG_THROTTLE_S)

    def _drop(self, counter: str, message: str, *, once_key: str | None = None) -> None:
        self.counters['drop_' + counter] += 1
        if once_key is not None:
            if once_key in self._logged:
                return
            self._logged.add(once_key)
            self.get_logger().warning(message)
            return
        self.get_logger().warning(message, throttle_duration_sec=LOG_THROTTLE_S)

    def destroy_node(self) -> None:
        """Stop the socket thread before the node goes."""
        transport = getattr(self, 'transport', None)
        if transport is not None:
            transport.stop()
        super().destroy_node()


def _priority(data_class: int) -> int | None:
    """Return the scheduling priority of an Envelope's data class (None if unknown)."""
    try:
        return DataClass(data_class).release_priority
    except ValueError:
        return None


def main(args=None) -> int:
    """Run the bridge (entry point `mm_bridge`)."""
    return run_node(BridgeNode, args)
