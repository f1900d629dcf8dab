"""
The data_reporter node: maps topics, parameters and timers onto the `Reporter` core.

Topics (relative, so `-r __ns:=/spot1` applies): publishes achord/outbox (Envelope),
achord/ack_out (Ack), buffer_status (BufferStatus), /diagnostics; subscribes achord/inbox,
achord/ack_in, link_status, and every shared topic it sends (serialized, any type).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any, Callable

from achord_msgs.msg import Ack, BufferStatus, Envelope, LinkStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.exceptions import InvalidHandle
from rclpy.node import Node
from rclpy.qos import HistoryPolicy
from rclpy.subscription import Subscription

from achord_common import qos
from achord_common.counters import LogOnce
from achord_common.data_classes import DataClass
from achord_common.entrypoint import run_node
from achord_common.health import (CounterWatch, Level, Problem, ProgressWatch, Rule,
                                  summary, worst)
from achord_common.link_status_auth import LinkStatusVerifier
from achord_common.param_spec import ParameterError
from achord_common.params import declare_all
from achord_common.team_key import require_key
from achord_common.type_loader import load_message_type, load_topic_type, UnknownTypeError
from achord_data_reporter import convert
from achord_data_reporter.config import BASE_SPECS, build_config, ReporterConfig, topic_specs
from achord_data_reporter.envelope_auth import EndToEndAuth
from achord_data_reporter.local_release import LocalRelease
from achord_data_reporter.records import Delivery
from achord_data_reporter.reporter import Reporter
from achord_data_reporter.store import Store, StoreError
from achord_data_reporter.transport_match import missing_transport

# Most messages one subscription callback takes from its queue before yielding to timers.
DRAIN_LIMIT = 200
# A transport topic without its bridge counterpart this long after start is a problem.
TRANSPORT_GRACE_S = 10.0
_NO_WAIT = Duration(seconds=0)
# Counters whose growth raises the level (achord_common.health); the first match wins.
# store_errors is not among them: a failing store is ERROR from its state, until a commit
# succeeds again.
HEALTH_RULES = (
    # Failed end-to-end authentication or the stream's consistency rules: somebody without
    # the key is forging or altering data (or a peer runs with another key).
    *(Rule(name, Level.ERROR, 'rejected: forged or altered') for name in (
        'envelopes_unauthenticated', 'envelopes_bad_auth', 'acks_unauthenticated',
        'acks_bad_auth', 'inconsistent_floor')),
    Rule('store_lost_rows', Level.ERROR, 'store rows lost to corruption'),
    Rule('acks_beyond_sent', Level.ERROR, 'Acks beyond anything sent (state of an older '
                                          'store of this robot, or forged)'),
    Rule('undeliverable', Level.ERROR, 'received data that cannot be republished'),
    # Messages lost by the size-limit policy (each also logged at ERROR once per stream).
    Rule('local_too_large', Level.ERROR, 'local messages above max_message_bytes refused'),
    Rule('refused_too_large', Level.ERROR, 'sent messages refused by the path as too large'),
    Rule('payload_too_large', Level.ERROR, 'Envelopes above max_message_bytes refused'),
    Rule('withheld_too_large', Level.ERROR, 'Envelopes withheld by their source as too '
                                            'large'),
    # A LinkStatus without a valid team-key tag, or replayed: ignored (a forger on local
    # DDS, or a bridge running without this reporter's key).
    Rule('link_status_rejected.*', Level.WARN, 'link_status ignored: unauthenticated or '
                                               'replayed'),
    Rule('type_mismatch', Level.WARN, 'Envelopes of another type than the topic\'s refused'),
    Rule('refused_unsaved_*', Level.WARN, 'data refused over max_unsaved_bytes'),
    Rule('refused_local_waiting', Level.WARN, 'Envelopes held back (unacknowledged) while '
                                              'local subscribers are slow'),
    Rule('store_moved_aside', Level.WARN, 'unreadable store moved aside'),
    Rule('stale_epoch', Level.WARN, 'Envelopes from a retired store epoch'),
    Rule('floor_advances', Level.WARN, 'floor advances (data the source no longer has)'),
    *(Rule(name, Level.WARN) for name in (
        'acks_other_epoch', 'acks_unknown_queue', 'decompress_failed', 'bad_codec',
        'bad_data_class', 'out_of_window', 'invalid_seq', 'invalid_names', 'unknown_type',
        'unconfigured_topic')),
)


class DataReporterNode(Node):
    """Reliable per-topic queues to peer robots, with end-to-end ACKs."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('data_reporter', **kwargs)
        self.config = self._read_config()
        #: Largest message this node queues (entrypoint.check_message_limits).
        self.sends_up_to_bytes = self.config.max_message_bytes
        # Every configured type must exist, or nothing starts (before the store is locked).
        self._msg_types: dict[str, Any] = {}
        for topic in self.config.topics:
            self._msg_types[topic.name] = load_topic_type(topic.name, topic.type_name)
        keys = require_key({'key_file': self.config.key_file,
                            'previous_key_file': self.config.previous_key_file,
                            'allow_unauthenticated': self.config.allow_unauthenticated},
                           what='Envelopes and Acks between reporters')
        if not keys.enabled:
            self.get_logger().warning(
                'allow_unauthenticated is true and there is no key_file: Envelopes and Acks '
                'are NOT authenticated; any DDS participant or bridge can forge, alter or '
                'reset a stream')
        # link_status decides pacing and the message limit: taken only tagged and fresh.
        self._link_status_auth = LinkStatusVerifier(keys)
        self._now = time.time
        self._log_once = LogOnce(lambda text: self.get_logger().warning(text))
        try:
            self.store = Store(self.config.store_path, seen_capacity=self.config.replay_memory,
                               log=lambda text: self.get_logger().error(text))
        except StoreError as error:
            raise ParameterError(f"parameter 'store_dir': {error}") from error
        if not self.config.store_path:
            self.get_logger().warning("store_dir is '': queues are in memory only and do not "
                                      'survive a restart')
        self.core = Reporter(self.config, self.store, now=self._now(),
                             log=lambda text: self.get_logger().warning(text),
                             log_error=lambda text: self.get_logger().error(text),
                             auth=EndToEndAuth(keys))
        if self.store.moved_aside:
            self.core.counters.inc('store_moved_aside')
        if self.store.salvage is not None:
            self.core.counters.inc('store_salvaged_rows', self.store.salvage.salvaged_rows)
            self.core.counters.inc('store_salvaged_queued', self.store.salvage.queued_messages)
            self.core.counters.inc('store_lost_rows', self.store.salvage.lost_rows)
            self.core.counters.inc('store_unreadable_pages', self.store.salvage.unreadable_pages)
        self._outbox = self.create_publisher(Envelope, 'achord/outbox', qos.TRANSPORT)
        self._ack_out = self.create_publisher(Ack, 'achord/ack_out', qos.TRANSPORT)
        self._status_pub = self.create_publisher(BufferStatus, 'buffer_status', qos.STATUS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', qos.STATUS)
        self._inbox = self._draining(Envelope, 'achord/inbox', self._on_envelope, qos.TRANSPORT)
        self._ack_in = self._draining(Ack, 'achord/ack_in', self._on_ack, qos.TRANSPORT)
        self._started = self._now()
        self.create_subscription(LinkStatus, 'link_status', self._on_link_status, qos.STATUS)
        self._republishers: dict[tuple[str, str], Any] = {}
        self._shed_reported: dict[tuple[str, str], int] = {}
        self._local: LocalRelease[tuple[str, str]] = LocalRelease(self.config.republish_depth)
        self._bad_types: set[tuple[str, str]] = set()
        self.disabled_topics: list[str] = []  # always empty: a bad type stops start-up
        # The local subscription of each topic it sends (its matched publishers are in
        # /diagnostics: a reporter that takes nothing says whether it sees a publisher).
        self._local_subs: dict[str, Subscription] = {}
        for topic in self.config.topics:
            if topic.destinations:
                self._subscribe_local(topic.name, topic.local_topic, topic.type_name,
                                      topic.data_class, dict(topic.qos_overrides))
        self._counter_watch = CounterWatch(HEALTH_RULES, quiet_s=self.config.diagnostics_quiet_s)
        self._progress_watch = ProgressWatch(
            stranded_after_s=self.config.diagnostics_stranded_after_s)
        # Runs only while there is work (`_wake` restarts it): idle topics cost nothing.
        self._tick_timer = self.create_timer(self.config.commit_period_s, self._tick)
        self.create_timer(self.config.status_period_s, self._publish_status)
        self.get_logger().info(
            f'data_reporter {self.config.robot_id}: sending '
            f'{[t.name for t in self.config.topics if t.destinations]}, store '
            f"{self.config.store_path or 'in memory'}")

    def _read_config(self) -> ReporterConfig:
        values = declare_all(self, BASE_SPECS)
        # Each listed name once (build_config refuses a name listed twice, naming it).
        for name in dict.fromkeys(values['topic_names']):
            if not isinstance(name, str) or not name:
                raise ParameterError(f"parameter 'topic_names' has an empty name: "
                                     f"{values['topic_names']!r}")
            values.update(declare_all(self, topic_specs(name)))
        return build_config(values, node_name=self.get_name())

    def _subscribe_local(self, name: str, local_topic: str, type_name: str,
                         data_class: DataClass, overrides: dict[str, Any]) -> None:
        msg_type = self._msg_types[name]

        def on_message(raw: bytes, info: dict) -> None:
            ident = None
            stamp, pub_seq = info.get('source_timestamp'), info.get('publication_sequence_number')
            if stamp is not None and pub_seq is not None:
                ident = (int(stamp), int(pub_seq))
            self.core.on_local(name, raw, ident, self._now())
            self._wake()

        self._local_subs[name] = self._draining(
            msg_type, local_topic, on_message, qos.profile_for(data_class, overrides),
            with_info=True, raw=True, qos_overriding_options=qos.overriding_options())

    def _draining(self, msg_type: Any, topic: str, handle: Callable[..., None], profile: Any,
                  *, with_info: bool = False, **kwargs: Any) -> Subscription:
        """
        Subscribe so that one executor wake-up takes every message already waiting.

        rclpy's default executor rebuilds its wait set in Python for each wake-up, which
        alone would cap the node near 1,000 messages/s; taking the rest of a burst here (the
        executor's own `take_message` call) costs a few microseconds per message.
        """
        holder: list[Subscription] = []

        def callback(msg: Any, info: dict) -> None:
            handle(msg, info) if with_info else handle(msg)
            sub = holder[0]
            for _ in range(DRAIN_LIMIT):
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except InvalidHandle:
                    return
                if taken is None:
                    return
                handle(*taken) if with_info else handle(taken[0])

        sub = self.create_subscription(msg_type, topic, callback, profile, **kwargs)
        holder.append(sub)
        return sub

    def _republisher(self, source: str, topic: str, type_name: str, data_class: int) -> Any:
        key = (source, topic)
        pub = self._republishers.get(key)
        if pub is not None or key in self._bad_types:
            return pub
        configured = self.config.topic(topic)
        try:
            msg_type = load_message_type(type_name)
        except UnknownTypeError as error:
            self._bad_types.add(key)
            self.get_logger().error(f"data from '{source}' on '{topic}' cannot be republished: "
                                    f'{error}; it stays unacknowledged at the source')
            return None
        name = self.config.republish_name(source, topic)
        overrides = dict(configured.qos_overrides) if configured is not None else {}
        profile = qos.republisher_profile(DataClass(data_class), overrides,
                                          self.config.republish_depth)
        pub = self.create_publisher(msg_type, name, profile,
                                    qos_overriding_options=qos.overriding_options())
        self._republishers[key] = pub
        if profile.history == HistoryPolicy.KEEP_LAST:
            self._local.set_window(key, profile.depth)
        return pub

    # -- callbacks ------------------------------------------------------------------------

    def _on_envelope(self, msg: Envelope) -> None:
        env = convert.from_envelope(msg)
        if not self.core.check_envelope(env):
            return  # counted; a forgery must not even create a republisher
        configured = self.config.topic(msg.topic)
        if msg.destination == self.config.robot_id and msg.data_class in (1, 2) and not (
                msg.raw_size == 0 and len(msg.payload) == 0) and (
                configured is None or configured.type_name == msg.type_name):
            # (a type other than the configured one is refused and counted by the core)
            if self._republisher(msg.source, msg.topic, msg.type_name, msg.data_class) is None:
                self.core.counters.inc('unknown_type')
                return
        self.core.on_envelope(env, self._now(), checked=True)
        self._wake()

    def _on_ack(self, msg: Ack) -> None:
        self.core.on_ack(convert.from_ack(msg), self._now())
        self._wake()

    def _on_link_status(self, msg: LinkStatus) -> None:
        verdict = self._link_status_auth.check(msg)
        if not verdict.accepted:
            self.core.counters.inc(f'link_status_rejected.{verdict.value}')
            self._log_once(f'linkstatus:{verdict.value}', (
                f'link_status from {msg.robot!r} ignored ({verdict.value}: '
                + ('no tag; does the mm_bridge run with the same key_file?'
                   if verdict.value == 'missing' else
                   'not newer than the last one taken' if verdict.value == 'replayed' else
                   'bad tag: forged, altered, or another key')
                + '); later ones are counted as link_status_rejected.' + verdict.value))
            return
        self.core.on_link_status(convert.from_link_status(msg), self._now(),
                                 carries_up_to_bytes=msg.max_message_bytes)
        self._wake()

    def _wake(self) -> None:
        """Restart the commit timer if an idle tick stopped it."""
        if self._tick_timer.is_canceled():
            self._tick_timer.reset()

    def _tick(self) -> None:
        self.core.transport_matched = self._outbox.get_subscription_count() > 0
        try:
            out = self.core.tick(self._now())
        except StoreError as error:
            self.core.counters.inc('store_errors')
            self.get_logger().error(
                f'{error} ({self.store.staged_bytes} bytes unsaved in memory, at most '
                f'max_unsaved_bytes = {self.config.max_unsaved_bytes}; refused so far: '
                f"{self.core.counters['refused_unsaved_local']} local messages, "
                f"{self.core.counters['refused_unsaved_envelopes']} Envelopes)",
                throttle_duration_sec=10.0)
            return
        for delivery in out.deliveries:
            self._local.add((delivery.source, delivery.topic), delivery)
        confirmed = self._local.pump(self._deliver, self._all_acked) if self._local else []
        self.core.local_backlog_bytes = self._local.bytes
        try:
            self.core.mark_published(confirmed)
        except StoreError as error:  # the next tick commits it
            self.core.counters.inc('store_errors')
            self.get_logger().error(str(error), throttle_duration_sec=10.0)
        for ack in out.acks:
            self._ack_out.publish(convert.to_ack(ack))
        for env in out.envelopes:
            self._outbox.publish(convert.to_envelope(env))
        if not self._local and self.core.idle():
            self._tick_timer.cancel()
            self.core.counters.inc('idle_stops')

    def _deliver(self, key: tuple[str, str], delivery: Delivery) -> bool:
        """Publish one delivery on its republisher; False if it has none (counted)."""
        pub = self._republisher(delivery.source, delivery.topic, delivery.type_name,
                                delivery.data_class)
        if pub is None:
            self.core.counters.inc('undeliverable')
            return False
        pub.publish(delivery.payload)
        return True

    def _all_acked(self, key: tuple[str, str]) -> bool:
        """Return whether every matched subscriber acknowledged all the republisher holds."""
        return self._republishers[key].wait_for_all_acked(_NO_WAIT)

    def _publish_status(self) -> None:
        now = self._now()
        status = self.core.buffer_status(now)
        # Only queues with something queued, shed or draining: an idle topic's entry is all
        # zeros, and 200 of them would make the 1 Hz message most of the idle cost.
        shown = dataclasses.replace(status, topics=tuple(
            t for t in status.topics if t.queued_messages or t.shed_messages
            or t.rate_bytes_per_s))
        self._status_pub.publish(convert.to_buffer_status(shown))
        health = self.core.health()
        diag = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: data reporter',
                                hardware_id=self.config.robot_id)
        problems = self._counter_watch.update(health, now)
        if self.store.failing:
            problems.insert(0, Problem(Level.ERROR, f'store commits fail ({self.store.failing}); '
                                                    f'{self.store.staged_bytes} bytes unsaved'))
        if not self.core.auth.enabled:
            problems.append(Problem(Level.WARN, 'NOT authenticated (allow_unauthenticated: '
                                                'true, no key_file)'))
        if self.disabled_topics:
            problems.append(Problem(Level.WARN, 'topics_disabled: '
                                                + ', '.join(self.disabled_topics)))
        queued: dict[str, int] = {}
        for entry in status.topics:
            queued[entry.destination] = queued.get(entry.destination, 0) + entry.queued_messages
        problems += self._progress_watch.update(
            {dest: (count, bool(health.get(f'connected.{dest}')),
                    health.get(f'acked_messages.{dest}', 0)) for dest, count in queued.items()},
            now)
        for entry in status.topics:  # overload: bounds dropped data since the last report
            key = (entry.topic, entry.destination)
            if entry.shed_messages > self._shed_reported.get(key, 0):
                shed = entry.shed_messages - self._shed_reported.get(key, 0)
                problems.append(Problem(Level.WARN, f'{entry.topic} to {entry.destination}: '
                                                    f'shed {shed} messages by its queue bounds'))
                self._shed_reported[key] = entry.shed_messages
        transport = self._transport_matches()
        missing = missing_transport(
            transport, sending=any(t.destinations for t in self.config.topics))
        if missing and now - self._started > TRANSPORT_GRACE_S:
            problems.append(Problem(Level.WARN, 'no transport (mm_bridge) matched on '
                                                + ', '.join(missing)))
        problems.sort(key=lambda p: -p.level)
        diag.level = bytes([int(worst(problems))])
        diag.message = summary(problems, 'ok')
        values = {'queued_messages': status.total_messages, 'queued_bytes': status.total_bytes,
                  'unsaved_bytes': self.store.staged_bytes,
                  'eta_s': status.total_eta_s, 'local_waiting': self._local.waiting,
                  'local_unacked': self._local.unacked,
                  'local_peak_waiting': self._local.peak_waiting,
                  'local_waiting_bytes': self.core.local_waiting_bytes(),
                  'local_peak_bytes': self._local.peak_bytes, **health,
                  **{f'matched.{name}': count for name, count in transport.items()},
                  **{f'publishers.{name}': sub.get_publisher_count()
                     for name, sub in self._local_subs.items()}}
        if self.disabled_topics:
            values['disabled_topics'] = ','.join(self.disabled_topics)  # type: ignore[assignment]
        diag.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(values.items())]
        array = DiagnosticArray(status=[diag])
        array.header.stamp = convert.to_time(now)
        self._diag_pub.publish(array)

    def _transport_matches(self) -> dict[str, int]:
        """Count the endpoints (a bridge's) this node's transport topics are matched with."""
        return {'achord/outbox': self._outbox.get_subscription_count(),
                'achord/ack_in': self.count_publishers(self._ack_in.topic_name),
                'achord/inbox': self.count_publishers(self._inbox.topic_name),
                'achord/ack_out': self._ack_out.get_subscription_count()}

    def destroy_node(self) -> None:
        """Release what is ready while ROS still runs, then commit everything and close."""
        if self.context.ok():
            self._tick()
        try:
            self.core.close()
        except StoreError as error:
            # Not committed: recovered as after a kill (resent by the source, replayed by
            # the local publishers).
            self.get_logger().error(f'final store commit failed: {error}')
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the data_reporter node."""
    return run_node(DataReporterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
