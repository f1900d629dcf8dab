"""The dispenser frame format: CRC, strict decoding with specific errors, stream resync."""

from achord_ncds.dispenser_protocol import (BadCrc, BadLength, BadStartByte, Command,
                                            crc16_ccitt, decode_frame, encode, Frame,
                                            FrameParser, MAX_PAYLOAD, Reply, reply, request,
                                            START, tag_of, data_of, Truncated, TrailingBytes,
                                            UnknownCommand)
import pytest


def test_crc_is_ccitt_false_with_the_standard_check_value():
    assert crc16_ccitt(b'123456789') == 0x29B1
    assert crc16_ccitt(b'') == 0xFFFF


def test_drop_frame_has_the_documented_layout():
    wire = encode(Frame(Command.DROP, 3))
    assert wire[:4] == bytes((START, 0x02, 3, 0))
    assert wire[4:] == crc16_ccitt(bytes((0x02, 3, 0))).to_bytes(2, 'big')
    assert len(wire) == 6


@pytest.mark.parametrize('frame', [
    Frame(Command.STATUS), Frame(Command.DROP, 5), Frame(Command.RESET),
    Frame(Reply.OK, 0, bytes(6)), Frame(Reply.JAMMED, 2), Frame(Reply.EMPTY, 4),
    Frame(Reply.ERROR, 9, b'\x01'), Frame(Reply.OK, 255, bytes(range(MAX_PAYLOAD))),
])
def test_every_command_and_reply_round_trips(frame):
    assert decode_frame(encode(frame)) == frame


def test_decoded_code_has_its_enum_type():
    assert decode_frame(encode(Frame(Reply.JAMMED, 1))).code is Reply.JAMMED
    assert decode_frame(encode(Frame(Command.DROP, 1))).code is Command.DROP


def test_flipped_bit_is_a_bad_crc():
    wire = bytearray(encode(Frame(Command.DROP, 1)))
    wire[2] ^= 0x04
    with pytest.raises(BadCrc, match='frame corrupted'):
        decode_frame(bytes(wire))


def test_wrong_crc_bytes_are_a_bad_crc():
    wire = bytearray(encode(Frame(Reply.OK, 0, b'abc')))
    wire[-1] ^= 0xFF
    with pytest.raises(BadCrc):
        decode_frame(bytes(wire))


@pytest.mark.parametrize('cut', [0, 1, 3, 4, 6, 8])
def test_short_input_is_truncated(cut):
    wire = encode(Frame(Reply.OK, 0, b'abc'))  # 9 bytes
    with pytest.raises(Truncated):
        decode_frame(wire[:cut])


def test_unknown_code_is_an_unknown_command_even_before_the_crc():
    with pytest.raises(UnknownCommand, match='unknown command code 0x7F'):
        decode_frame(bytes((START, 0x7F, 0, 0, 0, 0)))


def test_wrong_first_byte_is_a_bad_start_byte():
    with pytest.raises(BadStartByte, match='first byte is 0x00, expected start byte 0xA5'):
        decode_frame(b'\x00' + encode(Frame(Command.STATUS))[1:])


def test_overlong_length_is_rejected_without_waiting():
    with pytest.raises(BadLength, match='payload length 33 exceeds the maximum 32'):
        decode_frame(bytes((START, 0x81, 0, 33)))


def test_bytes_after_the_frame_are_rejected():
    with pytest.raises(TrailingBytes, match='1 bytes after a complete 6-byte frame'):
        decode_frame(encode(Frame(Command.STATUS)) + b'\x00')


@pytest.mark.parametrize('kwargs, message', [
    ({'slot': 256}, 'slot = 256, expected 0..255'),
    ({'payload': bytes(33)}, 'payload is 33 bytes, at most 32'),
])
def test_frame_that_cannot_be_encoded_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Frame(Command.DROP, **kwargs)


def test_parser_accepts_a_frame_split_byte_by_byte():
    parser = FrameParser()
    wire = encode(Frame(Reply.OK, 0, b'\x00\x01\x02'))
    frames = []
    for i in range(len(wire)):
        frames += parser.feed(wire[i:i + 1])
        assert parser.pending == (0 if i == len(wire) - 1 else i + 1)
    assert frames == [Frame(Reply.OK, 0, b'\x00\x01\x02')]


def test_parser_skips_noise_and_counts_it():
    parser = FrameParser()
    frames = parser.feed(b'\x00\x11\x22' + encode(Frame(Command.RESET)) + b'\x33')
    assert frames == [Frame(Command.RESET)]
    assert parser.counters['discarded_bytes'] == 4
    assert parser.counters['frames'] == 1


def test_parser_recovers_a_frame_hidden_behind_a_false_header():
    # A start byte and a plausible header in the noise announce a frame that swallows the real
    # one; the CRC fails, only the false start byte is dropped, and the rescan finds the frame.
    real = encode(Frame(Command.DROP, 2))
    parser = FrameParser()
    frames = parser.feed(bytes((START, 0x01, 0x00, 0x04)) + real)
    assert frames == [Frame(Command.DROP, 2)]
    assert parser.counters['bad_crc'] == 1


def test_parser_rejects_unknown_code_and_overlong_length_at_once():
    parser = FrameParser()
    assert parser.feed(bytes((START, 0x7F))) == []
    assert parser.feed(bytes((START, 0x01, 0, 200))) == []
    assert parser.counters['unknown_command'] == 1 and parser.counters['bad_length'] == 1
    assert parser.pending == 0


def test_flush_gives_up_a_partial_frame_and_rescans_what_follows():
    real = encode(Frame(Reply.EMPTY, 1))
    parser = FrameParser()
    # A false header announces 20 payload bytes; only the 6-byte real frame follows.
    assert parser.feed(bytes((START, 0x81, 0, 20)) + real) == []
    assert parser.flush() == [Frame(Reply.EMPTY, 1)]
    assert parser.counters['truncated'] == 1 and parser.pending == 0


def test_request_carries_its_tag_and_the_reply_echoes_it_before_the_data():
    drop = request(Command.DROP, tag=42, slot=3)
    assert (drop.slot, drop.payload) == (3, b'\x2a')
    status = reply(Reply.OK, tag=42, data=bytes([0, 1, 2]))
    assert tag_of(status) == 42 and data_of(status) == bytes([0, 1, 2])
    assert tag_of(Frame(Reply.OK)) is None
