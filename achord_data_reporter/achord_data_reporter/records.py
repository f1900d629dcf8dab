"""
The reporter core's own forms of what travels in and out (no ROS types here).

`convert.py` turns these into achord_msgs messages and back, so the core never imports a
generated type.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math


@dataclass(frozen=True)
class EnvelopeData:
    """One reliable message between two reporters (achord_msgs/Envelope)."""

    source: str
    destination: str
    topic: str
    type_name: str
    data_class: int
    seq: int
    codec: int
    raw_size: int
    payload: bytes
    stamp_s: float
    epoch: int = 0
    floor: int = 0
    auth: bytes = b''  # end-to-end tag (envelope_auth.py); empty from a source without a key

    @property
    def is_skip_marker(self) -> bool:
        """Return whether this says 'everything <= seq you do not have was shed'."""
        # A serialized ROS message is never empty (CDR has a 4-byte header), so an empty
        # payload with raw_size 0 cannot be data.
        return self.raw_size == 0 and not self.payload

    @property
    def is_withheld(self) -> bool:
        """Return whether this says 'seq is above a size limit on the path: skip it'."""
        return self.raw_size > 0 and not self.payload


@dataclass(frozen=True)
class AckData:
    """An end-to-end acknowledgement (achord_msgs/Ack)."""

    source: str
    destination: str
    topic: str
    cumulative: int
    ranges: tuple[tuple[int, int], ...]
    stamp_s: float
    epoch: int = 0
    auth: bytes = b''  # end-to-end tag (envelope_auth.py); empty from a receiver without a key
    max_message_bytes: int = 0  # the receiver's limit; 0: not said


@dataclass(frozen=True)
class PeerLinkData:
    """What the transport says about one peer (achord_msgs/PeerLink, the fields we use)."""

    peer: str
    connected: bool
    send_rate_bytes_per_s: float
    queued_bytes: int
    rtt_s: float = math.nan


@dataclass(frozen=True)
class Delivery:
    """A received message to republish locally, as the original serialized bytes."""

    source: str
    topic: str
    type_name: str
    data_class: int
    seq: int
    payload: bytes
    epoch: int = 0


@dataclass(frozen=True)
class TopicBufferData:
    """One (topic, destination) queue (achord_msgs/TopicBuffer)."""

    topic: str
    destination: str
    data_class: int
    queued_messages: int
    queued_bytes: int
    oldest_age_s: float
    rate_bytes_per_s: float
    eta_s: float
    shed_messages: int


@dataclass(frozen=True)
class BufferStatusData:
    """All queues of this robot (achord_msgs/BufferStatus)."""

    robot: str
    stamp_s: float
    topics: tuple[TopicBufferData, ...]
    total_messages: int
    total_bytes: int
    total_eta_s: float


@dataclass
class TickOutput:
    """What one commit tick releases, in the order the node must publish it."""

    deliveries: list[Delivery] = field(default_factory=list)
    acks: list[AckData] = field(default_factory=list)
    envelopes: list[EnvelopeData] = field(default_factory=list)
