"""The generated interfaces import, carry their constants and survive CDR serialization."""

from achord_msgs.msg import Ack, BufferStatus, Envelope, LinkStatus, SeqRange
from rclpy.serialization import deserialize_message, serialize_message


def test_envelope_round_trips_through_cdr_with_binary_payload():
    env = Envelope(source='spot1', destination='base', topic='artifacts',
                   type_name='std_msgs/msg/String',
                   data_class=Envelope.DATA_CLASS_MISSION_CRITICAL, seq=2**40 + 7,
                   codec=Envelope.CODEC_BZIP2, raw_size=3, payload=bytes(range(256)) * 4,
                   epoch=2**63 - 5, floor=2**40)
    back = deserialize_message(serialize_message(env), Envelope)
    assert back.seq == 2**40 + 7
    assert (back.epoch, back.floor) == (2**63 - 5, 2**40)
    assert bytes(back.payload) == bytes(range(256)) * 4
    assert back.data_class == Envelope.DATA_CLASS_MISSION_CRITICAL


def test_ack_carries_selective_ranges():
    ack = Ack(source='base', destination='spot1', topic='map', cumulative=10,
              ranges=[SeqRange(first=12, last=15), SeqRange(first=20, last=20)], epoch=99)
    back = deserialize_message(serialize_message(ack), Ack)
    assert [(r.first, r.last) for r in back.ranges] == [(12, 15), (20, 20)]
    assert back.epoch == 99


def test_data_class_and_codec_constants_are_distinct():
    assert Envelope.DATA_CLASS_KEY != Envelope.DATA_CLASS_MISSION_CRITICAL
    codecs = {Envelope.CODEC_NONE, Envelope.CODEC_BZIP2, Envelope.CODEC_ZLIB, Envelope.CODEC_LZMA}
    assert len(codecs) == 4


def test_status_messages_hold_lists_of_entries():
    assert BufferStatus().topics == []
    assert LinkStatus().peers == []


def test_enumeration_values_have_names_for_logs():
    from achord_msgs.msg import BehaviorState, NcdsStatus
    from achord_msgs.names import behavior_state_name, constant_name, ncds_phase_name
    assert behavior_state_name(BehaviorState.STATE_EXPLORING) == 'EXPLORING'
    assert behavior_state_name(BehaviorState.STATE_WAITING) == 'WAITING'
    assert ncds_phase_name(NcdsStatus.PHASE_BACKTRACKING) == 'BACKTRACKING'
    assert behavior_state_name(BehaviorState().state) is None  # 0: never published
    assert behavior_state_name(200) is None and ncds_phase_name(200) is None
    assert constant_name(NcdsStatus, 'SLOT_', NcdsStatus.SLOT_JAMMED) == 'JAMMED'


def test_every_phase_and_state_constant_is_distinct():
    from achord_msgs.msg import BehaviorState, NcdsStatus
    from achord_msgs.names import constants
    assert sorted(constants(NcdsStatus, 'PHASE_').values()) == [
        'ANNOUNCED', 'BACKOFF', 'BACKTRACKING', 'DROPPING', 'EXHAUSTED', 'IDLE']
    assert sorted(constants(BehaviorState, 'STATE_').values()) == [
        'EXPLORING', 'RETURNING', 'WAITING']
