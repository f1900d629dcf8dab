"""The simulated dispenser answers the protocol like the device: drops, jams, empties, errors."""

import random

from achord_ncds.dispenser_protocol import (Command, decode_frame, encode, ErrorCode, Frame,
                                            FrameParser, Reply, reply, request, SlotState)
from achord_ncds.simulated_dispenser import NCDS_CAPACITY, SimulatedDispenser
import pytest

TAG = 7


def device(**kwargs):
    return SimulatedDispenser(rng=random.Random(kwargs.pop('seed', 1)), **kwargs)


def ask(dispenser, command, slot=0, tag=TAG):
    return decode_frame(dispenser.feed(encode(request(command, tag=tag, slot=slot))))


def test_has_the_design_capacity_all_loaded():
    dispenser = device()
    assert NCDS_CAPACITY == 6
    assert dispenser.slot_states == (SlotState.LOADED,) * 6


def test_status_reports_one_byte_per_slot_after_the_tag():
    dispenser = device()
    ask(dispenser, Command.DROP, 1)
    assert ask(dispenser, Command.STATUS, tag=9) == reply(Reply.OK, tag=9,
                                                          data=bytes([0, 1, 0, 0, 0, 0]))


def test_drop_empties_the_slot_and_a_second_drop_says_empty():
    dispenser = device()
    assert ask(dispenser, Command.DROP, 0) == reply(Reply.OK, tag=TAG, slot=0)
    assert ask(dispenser, Command.DROP, 0, tag=8) == reply(Reply.EMPTY, tag=8, slot=0)
    assert dispenser.counters['drops'] == 1


def test_stuck_slot_jams_every_time_until_reset_clears_the_flag():
    dispenser = device(stuck_slots=[2])
    assert ask(dispenser, Command.DROP, 2) == reply(Reply.JAMMED, tag=TAG, slot=2)
    assert dispenser.slot_states[2] is SlotState.JAMMED
    assert ask(dispenser, Command.DROP, 2) == reply(Reply.JAMMED, tag=TAG, slot=2)
    assert ask(dispenser, Command.RESET) == reply(Reply.OK, tag=TAG)
    assert dispenser.slot_states[2] is SlotState.LOADED


def test_jam_probability_one_always_jams_and_zero_never():
    always, never = device(jam_probability=1.0), device(jam_probability=0.0)
    for slot in range(6):
        assert ask(always, Command.DROP, slot).code is Reply.JAMMED
        assert ask(never, Command.DROP, slot).code is Reply.OK


def test_jams_repeat_exactly_for_the_same_seed():
    def run(seed):
        dispenser = device(seed=seed, jam_probability=0.5)
        return [ask(dispenser, Command.DROP, slot % 6).code for slot in range(12)]
    print('seed 7')
    assert run(7) == run(7)
    assert Reply.JAMMED in run(7) and Reply.OK in run(7)


@pytest.mark.parametrize('frame, code', [
    (request(Command.DROP, tag=TAG, slot=6), ErrorCode.BAD_SLOT),
    (reply(Reply.OK, tag=TAG), ErrorCode.NOT_A_REQUEST),
    (Frame(Command.STATUS, 0, bytes([TAG, 0])), ErrorCode.BAD_PAYLOAD),
])
def test_bad_request_gets_an_error_reply_with_a_code(frame, code):
    dispenser = device()
    answer = decode_frame(dispenser.feed(encode(frame)))
    assert answer == reply(Reply.ERROR, tag=TAG, slot=frame.slot, data=bytes([code]))
    assert dispenser.counters['errors'] == 1


def test_untagged_request_is_a_bad_payload_with_tag_zero():
    dispenser = device()
    answer = decode_frame(dispenser.feed(encode(Frame(Command.DROP, 0))))
    assert answer == reply(Reply.ERROR, tag=0, data=bytes([ErrorCode.BAD_PAYLOAD]))
    assert dispenser.slot_states[0] is SlotState.LOADED


def test_corrupted_request_gets_no_reply_and_is_counted():
    dispenser = device()
    wire = bytearray(encode(request(Command.DROP, tag=TAG)))
    wire[-1] ^= 1
    assert dispenser.feed(bytes(wire)) == b''
    assert dispenser.parser_counters['bad_crc'] == 1
    assert dispenser.slot_states[0] is SlotState.LOADED


def test_requests_in_one_chunk_get_replies_in_order():
    dispenser = device()
    wire = (encode(request(Command.DROP, tag=1)) + b'\x00'
            + encode(request(Command.DROP, tag=2)))
    parser = FrameParser()
    assert parser.feed(dispenser.feed(wire)) == [reply(Reply.OK, tag=1),
                                                 reply(Reply.EMPTY, tag=2)]


def test_reload_fills_every_slot():
    dispenser = device()
    ask(dispenser, Command.DROP, 3)
    dispenser.reload()
    assert dispenser.slot_states == (SlotState.LOADED,) * 6


@pytest.mark.parametrize('kwargs, message', [
    ({'slots': 0}, 'slots = 0, expected 1..255'),
    ({'jam_probability': 1.5}, 'jam_probability = 1.5, expected 0..1'),
])
def test_bad_device_settings_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        device(**kwargs)
