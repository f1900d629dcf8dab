"""When link_status goes out before its period (status_trigger.py)."""

import math

from achord_mm_bridge.status_trigger import FALL, link_views, LinkView, RISE, StatusTrigger
import pytest
from simnet import make_pair, SimNet


def _sent(trigger, now, **views):
    trigger.sent(now, views)


def test_a_peer_it_has_not_reported_is_due_at_once():
    trigger = StatusTrigger(0.05)
    assert trigger.due(0.0, {'base': LinkView(False, 0.0)})
    _sent(trigger, 0.0, base=LinkView(False, 0.0))
    assert not trigger.due(1.0, {'base': LinkView(False, 0.0)})
    assert trigger.due(1.0, {'base': LinkView(False, 0.0), 'spot2': LinkView(False, 0.0)})


def test_up_and_down_are_due_but_not_within_the_interval():
    trigger = StatusTrigger(0.05)
    _sent(trigger, 0.0, base=LinkView(False, 0.0))
    up = {'base': LinkView(True, 16000.0)}
    assert not trigger.due(0.04, up)  # at most every min_interval_s
    assert trigger.due(0.05, up)
    _sent(trigger, 0.05, **up)
    assert trigger.due(0.2, {'base': LinkView(False, 0.0)})


@pytest.mark.parametrize('factor, due', [
    (RISE, True), (RISE * 0.99, False), (1.0, False), (0.8, False),  # a 20 % cut: periodic
    (FALL * 1.01, False), (FALL, True), (0.0, True), (10.0, True)])
def test_a_rate_is_due_when_it_moved_far_enough(factor, due):
    trigger = StatusTrigger(0.05)
    _sent(trigger, 0.0, base=LinkView(True, 100000.0))
    assert trigger.due(1.0, {'base': LinkView(True, 100000.0 * factor)}) is due


def test_a_rate_from_zero_is_due_and_nan_is_not_a_change():
    trigger = StatusTrigger(0.05)
    _sent(trigger, 0.0, base=LinkView(True, 0.0))
    assert not trigger.due(1.0, {'base': LinkView(True, 0.0)})
    assert trigger.due(1.0, {'base': LinkView(True, 1.0)})
    _sent(trigger, 1.0, base=LinkView(True, math.nan))
    assert not trigger.due(2.0, {'base': LinkView(True, 5.0)})


def test_zero_interval_never_reports_early_and_negative_is_refused():
    trigger = StatusTrigger(0.0)
    assert not trigger.due(10.0, {'base': LinkView(True, 1.0)})
    with pytest.raises(ValueError):
        StatusTrigger(-0.1)


def test_an_early_look_at_the_link_leaves_its_averages_alone():
    # Goodput and loss are averaged per periodic report: a look taken for the trigger, every
    # 50 ms, must not count as one (it would make them ten times as jumpy).
    a, b = make_pair(rate=1e6)
    net = SimNet({'a': a, 'b': b}, loss=0.2, seed=4)
    for _ in range(100):
        a.submit('b', 't', bytes(5000))
    net.run_until(lambda: False, limit_s=0.3)
    first = a.stats(net.now)[0]
    net.run_until(lambda: False, limit_s=0.2)
    link = a.links['b']
    before = (link.goodput, link.loss, link.retx_per_new)
    for _ in range(5):
        a.stats(net.now, smooth=False)
        net.now += 0.06
    assert (link.goodput, link.loss, link.retx_per_new) == before
    assert first.loss == before[1]
    a.stats(net.now)
    assert (link.goodput, link.loss, link.retx_per_new) != before


def test_the_early_look_takes_what_the_full_figures_say_without_building_them():
    # The look every status_min_interval_s once built every figure of every link (under the
    # socket thread's lock) to compare two per peer; Engine.link_views takes only those, and
    # as the full figures do, a link that went down gets back the loss from before its
    # silence (the reports during the silence moved it). A twin engine, driven alike, takes
    # the full figures.
    a, b = make_pair(rate=1e6)
    twin_a, twin_b = make_pair(rate=1e6)
    nets = [SimNet({'a': a, 'b': b}, loss=0.2, seed=4),
            SimNet({'a': twin_a, 'b': twin_b}, loss=0.2, seed=4)]
    seen, loss_restored = set(), False
    for step in range(75):
        for engine, net in zip((a, twin_a), nets):
            if step in (0, 24):
                for _ in range(100):
                    engine.submit('b', 't', bytes(5000))
            net.cut = 25 <= step < 55  # down (dead_after_s) and back
            net.run_until(lambda: False, limit_s=0.1)
        now = nets[0].now
        assert nets[1].now == now
        before = a.links['b'].loss
        views = a.link_views()
        loss_restored |= a.links['b'].loss != before
        assert views == link_views(twin_a.stats(now, smooth=False))
        assert all(isinstance(view, LinkView) for view in views.values())
        assert a.links['b'].loss == twin_a.links['b'].loss
        seen.add(views['b'].connected)
        if step % 3 == 2:  # a periodic report: the averages move, the same on both
            assert a.stats(now) == twin_a.stats(now)
    assert seen == {True, False} and loss_restored
