"""Conversions between achord_msgs messages and the reporter core's records."""

from __future__ import annotations

import math

from achord_msgs.msg import Ack, BufferStatus, Envelope, SeqRange, TopicBuffer
from builtin_interfaces.msg import Time

from achord_data_reporter.records import (AckData, BufferStatusData, EnvelopeData,
                                          PeerLinkData)


def to_time(stamp_s: float) -> Time:
    """Turn seconds since the epoch into a ROS Time."""
    if not math.isfinite(stamp_s) or stamp_s < 0:
        return Time()
    sec = int(stamp_s)
    return Time(sec=sec, nanosec=min(999_999_999, int(round((stamp_s - sec) * 1e9))))


def from_time(stamp: Time) -> float:
    """Turn a ROS Time into seconds since the epoch."""
    return stamp.sec + stamp.nanosec * 1e-9


def to_envelope(env: EnvelopeData) -> Envelope:
    """Build the Envelope message of a record."""
    msg = Envelope()
    msg.source = env.source
    msg.destination = env.destination
    msg.topic = env.topic
    msg.type_name = env.type_name
    msg.data_class = env.data_class
    msg.seq = env.seq
    msg.codec = env.codec
    msg.raw_size = env.raw_size
    msg.payload = env.payload
    msg.stamp = to_time(env.stamp_s)
    msg.epoch = env.epoch
    msg.floor = env.floor
    msg.auth = env.auth
    return msg


def from_envelope(msg: Envelope) -> EnvelopeData:
    """Read an Envelope message."""
    return EnvelopeData(source=msg.source, destination=msg.destination, topic=msg.topic,
                        type_name=msg.type_name, data_class=msg.data_class, seq=msg.seq,
                        codec=msg.codec, raw_size=msg.raw_size, payload=bytes(msg.payload),
                        stamp_s=from_time(msg.stamp), epoch=msg.epoch, floor=msg.floor,
                        auth=bytes(msg.auth))


def to_ack(ack: AckData) -> Ack:
    """Build the Ack message of a record."""
    return Ack(source=ack.source, destination=ack.destination, topic=ack.topic,
               cumulative=ack.cumulative,
               ranges=[SeqRange(first=a, last=b) for a, b in ack.ranges],
               stamp=to_time(ack.stamp_s), epoch=ack.epoch,
               max_message_bytes=ack.max_message_bytes, auth=ack.auth)


def from_ack(msg: Ack) -> AckData:
    """Read an Ack message."""
    return AckData(source=msg.source, destination=msg.destination, topic=msg.topic,
                   cumulative=msg.cumulative,
                   ranges=tuple((r.first, r.last) for r in msg.ranges),
                   stamp_s=from_time(msg.stamp), epoch=msg.epoch, auth=bytes(msg.auth),
                   max_message_bytes=msg.max_message_bytes)


def from_link_status(msg) -> list[PeerLinkData]:
    """Read the peers of a LinkStatus message."""
    return [PeerLinkData(peer=p.peer, connected=p.connected,
                         send_rate_bytes_per_s=p.send_rate_bytes_per_s,
                         queued_bytes=p.queued_bytes, rtt_s=p.rtt_s) for p in msg.peers]


def to_buffer_status(status: BufferStatusData) -> BufferStatus:
    """Build the BufferStatus message of a record."""
    msg = BufferStatus()
    msg.header.stamp = to_time(status.stamp_s)
    msg.robot = status.robot
    msg.topics = [TopicBuffer(
        topic=t.topic, destination=t.destination, data_class=t.data_class,
        queued_messages=t.queued_messages, queued_bytes=t.queued_bytes,
        oldest_age_s=t.oldest_age_s, rate_bytes_per_s=t.rate_bytes_per_s, eta_s=t.eta_s,
        shed_messages=t.shed_messages) for t in status.topics]
    msg.total_messages = status.total_messages
    msg.total_bytes = status.total_bytes
    msg.total_eta_s = status.total_eta_s
    return msg
