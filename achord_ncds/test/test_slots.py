"""Jam handling: retry a jammed slot once, then mark it jammed and move to the next slot."""

from achord_ncds.dispenser_protocol import Command, Frame, Reply
from achord_ncds.slots import DropResult, Next, result_of, SlotBook, SlotDecision, SlotUse
import pytest


def test_first_jam_retries_the_same_slot():
    book = SlotBook(6)
    assert book.record(0, DropResult.JAMMED) == SlotDecision(Next.RETRY, 0)
    assert book.uses[0] is SlotUse.LOADED


def test_second_jam_marks_the_slot_and_moves_on():
    book = SlotBook(6)
    book.record(0, DropResult.JAMMED)
    assert book.record(0, DropResult.JAMMED) == SlotDecision(Next.NEXT_SLOT, 1)
    assert book.uses[0] is SlotUse.JAMMED and book.remaining == 5


def test_jam_then_success_uses_the_slot():
    book = SlotBook(6)
    book.record(0, DropResult.JAMMED)
    assert book.record(0, DropResult.OK) == SlotDecision(Next.DONE, 0)
    assert book.uses[0] is SlotUse.USED and book.next_slot() == 1


def test_timeout_counts_like_a_jam():
    book = SlotBook(6)
    assert book.record(0, DropResult.TIMEOUT).next is Next.RETRY
    assert book.record(0, DropResult.TIMEOUT) == SlotDecision(Next.NEXT_SLOT, 1)
    assert book.counters['timeout'] == 2


def test_empty_reply_moves_on_without_retry():
    book = SlotBook(6)
    assert book.record(0, DropResult.EMPTY) == SlotDecision(Next.NEXT_SLOT, 1)
    assert book.uses[0] is SlotUse.EMPTY


def test_error_reply_marks_the_slot_failed():
    book = SlotBook(6)
    assert book.record(2, DropResult.ERROR).next is Next.NEXT_SLOT
    assert book.uses[2] is SlotUse.FAILED


def test_last_slot_failing_exhausts_the_dispenser():
    book = SlotBook(2)
    book.record(0, DropResult.OK)
    book.record(1, DropResult.JAMMED)
    assert book.record(1, DropResult.JAMMED) == SlotDecision(Next.EXHAUSTED, None)
    assert book.remaining == 0 and book.next_slot() is None


def test_slot_out_of_range_is_refused():
    with pytest.raises(ValueError, match='slot = 6, expected 0..5'):
        SlotBook(6).record(6, DropResult.OK)


@pytest.mark.parametrize('reply, result', [
    (Reply.OK, DropResult.OK), (Reply.JAMMED, DropResult.JAMMED),
    (Reply.EMPTY, DropResult.EMPTY), (Reply.ERROR, DropResult.ERROR),
])
def test_replies_map_to_results(reply, result):
    assert result_of(Frame(reply, 0)) is result


def test_a_request_code_as_reply_is_an_error():
    assert result_of(Frame(Command.DROP, 0)) is DropResult.ERROR


def test_sync_marks_slots_the_device_reports_empty():
    book = SlotBook(6)
    book.record(0, DropResult.OK)
    assert book.sync([1, 1, 0, 2, 0, 1]) == 2
    assert book.uses[:2] == (SlotUse.USED, SlotUse.EMPTY)
    assert book.uses[5] is SlotUse.EMPTY and book.next_slot() == 2


def test_sync_with_the_wrong_slot_count_names_the_parameter():
    with pytest.raises(ValueError, match='STATUS reports 4 slots, the dispenser has 6: check '
                                         'the slots parameter'):
        SlotBook(6).sync([0, 0, 0, 0])
