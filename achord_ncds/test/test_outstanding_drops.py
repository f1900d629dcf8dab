"""The unanswered DROPs: the current one, those given up, tags reused."""

from achord_ncds.outstanding_drops import OutstandingDrops


def test_an_answer_names_its_slot_and_whether_it_is_the_current_drop():
    drops = OutstandingDrops()
    drops.sent(1, slot=0)
    drops.sent(2, slot=1)  # the first was given up, the retry is current
    assert drops.answer(2) == (1, True) and drops.current is None
    assert drops.answer(1) == (0, False)  # a late answer to the one given up
    assert drops.answer(1) is None  # answered once


def test_a_drop_not_sent_and_a_reused_tag_are_forgotten():
    drops = OutstandingDrops()
    drops.sent(5, slot=2)
    drops.not_sent()
    assert drops.current is None and drops.answer(5) is None
    drops.sent(6, slot=3)
    drops.forget(6)
    assert drops.answer(6) is None


def test_only_the_newest_are_kept():
    drops = OutstandingDrops(kept=3)
    for tag in range(5):
        drops.sent(tag, slot=tag)
    answers = [drops.answer(t) for t in range(5)]
    assert answers == [None, None, (2, False), (3, False), (4, True)]
