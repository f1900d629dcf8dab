"""Goal arbitration: priority order, freshness, newest goal per source."""

import math

from achord_behaviors.goal_arbitration import (ArbitrationConfig, arbitrate, DEFAULT_PRIORITY,
                                               Goal, GoalBoard, GoalSource)
from hypothesis import given, settings, strategies as st
import pytest

EXPLORE, RETURN, DROP = (GoalSource.EXPLORATION, GoalSource.RETURN_TO_COMMS,
                         GoalSource.DROP_BACKTRACK)


def goal(source, stamp_s=100.0, label=''):
    return Goal(source, 1.0, 2.0, stamp_s, label)


def test_nothing_proposed_chooses_nothing():
    result = arbitrate([], now_s=100.0)
    assert result.chosen is None and result.suppressed == () and result.stale == ()


def test_exploration_alone_is_chosen():
    assert arbitrate([goal(EXPLORE)], now_s=100.0).chosen == goal(EXPLORE)


def test_return_to_comms_beats_exploration():
    result = arbitrate([goal(EXPLORE), goal(RETURN)], now_s=100.0)
    assert result.chosen.source is RETURN
    assert result.suppressed == (goal(EXPLORE),)


def test_drop_backtrack_beats_everything_by_default():
    result = arbitrate([goal(EXPLORE), goal(RETURN), goal(DROP)], now_s=100.0)
    assert result.chosen.source is DROP
    assert [g.source for g in result.suppressed] == [RETURN, EXPLORE]


def test_priority_order_is_configurable():
    config = ArbitrationConfig(priority=(RETURN, DROP, EXPLORE))
    result = arbitrate([goal(EXPLORE), goal(DROP), goal(RETURN)], now_s=100.0, config=config)
    assert result.chosen.source is RETURN


def test_newest_goal_of_the_same_source_wins():
    old, new = goal(EXPLORE, 95.0, 'old'), goal(EXPLORE, 99.0, 'new')
    result = arbitrate([old, new], now_s=100.0)
    assert result.chosen == new and result.suppressed == (old,)


def test_stale_goal_is_ignored_even_with_higher_priority():
    stale = goal(DROP, stamp_s=89.0)
    result = arbitrate([stale, goal(EXPLORE)], now_s=100.0)
    assert result.chosen.source is EXPLORE and result.stale == (stale,)


def test_goal_exactly_max_age_old_is_still_fresh():
    assert arbitrate([goal(RETURN, stamp_s=90.0)], now_s=100.0).chosen is not None


def test_equal_stamps_are_broken_by_label_deterministically():
    a, b = goal(RETURN, label='a'), goal(RETURN, label='b')
    assert arbitrate([b, a], now_s=100.0).chosen == a


def test_default_priority_lists_every_source_once():
    assert sorted(DEFAULT_PRIORITY, key=lambda s: s.value) == sorted(GoalSource,
                                                                     key=lambda s: s.value)


@pytest.mark.parametrize('priority', [(RETURN, EXPLORE), (RETURN, RETURN, EXPLORE), ()])
def test_priority_missing_or_repeating_a_source_is_rejected(priority):
    with pytest.raises(ValueError, match='must list each of drop_backtrack, return_to_comms, '
                                         'exploration exactly once'):
        ArbitrationConfig(priority=priority)


@pytest.mark.parametrize('age', [0.0, -1.0, math.nan])
def test_bad_max_age_is_rejected(age):
    with pytest.raises(ValueError, match='max_age_s'):
        ArbitrationConfig(max_age_s=age)


def test_goal_with_non_finite_position_is_rejected():
    with pytest.raises(ValueError, match='exploration goal: x_m = nan'):
        Goal(EXPLORE, math.nan, 0.0, 1.0)


def test_source_parses_from_parameter_text():
    assert GoalSource.parse(' Return_To_Comms ') is RETURN
    with pytest.raises(ValueError, match="unknown goal source 'dig'"):
        GoalSource.parse('dig')


sources = st.sampled_from(list(GoalSource))
goals = st.lists(st.builds(goal, sources, st.floats(0.0, 100.0), st.sampled_from('abc')),
                 max_size=8)


@settings(max_examples=300, derandomize=True)
@given(goals, st.permutations(list(GoalSource)))
def test_chosen_goal_is_the_newest_fresh_one_of_the_best_source(proposed, priority):
    config = ArbitrationConfig(priority=tuple(priority))
    result = arbitrate(proposed, now_s=100.0, config=config)
    fresh = [g for g in proposed if 100.0 - g.stamp_s <= config.max_age_s]
    # Every proposed goal is accounted for exactly once.
    assert sorted(map(repr, [*([result.chosen] if result.chosen else []), *result.suppressed,
                             *result.stale])) == sorted(map(repr, proposed))
    if not fresh:
        assert result.chosen is None
        return
    best = min(priority.index(g.source) for g in fresh)
    candidates = [g for g in fresh if priority.index(g.source) == best]
    assert result.chosen.source is priority[best]
    assert result.chosen.stamp_s == max(g.stamp_s for g in candidates)
    # The choice does not depend on the order the goals were proposed in.
    assert arbitrate(list(reversed(proposed)), now_s=100.0, config=config).chosen == \
        result.chosen


def test_board_keeps_the_newest_proposal_per_source_and_reports_changes():
    board = GoalBoard()
    board.propose(goal(EXPLORE, 99.0, 'f1'))
    first = board.decide(100.0)
    assert first.changed and first.arbitration.chosen.label == 'f1'
    assert not board.decide(100.5).changed  # same choice
    board.propose(goal(EXPLORE, 95.0, 'f2'))  # newest received wins, whatever its stamp
    assert board.decide(100.5).arbitration.chosen.label == 'f2'
    assert len(board.goals()) == 1


def test_board_return_to_comms_overrides_exploration_and_withdraw_falls_back():
    board = GoalBoard()
    board.propose(goal(EXPLORE, 99.0, 'frontier'))
    board.decide(100.0)
    board.propose(goal(RETURN, 99.5, 'cp'))
    decision = board.decide(100.0)
    assert decision.changed and decision.arbitration.chosen.source is RETURN
    assert [g.label for g in decision.arbitration.suppressed] == ['frontier']
    board.withdraw(RETURN)
    decision = board.decide(100.0)
    assert decision.changed and decision.arbitration.chosen.source is EXPLORE
    assert board.counters['withdrawals'] == 1 and board.counters['choice_changes'] == 3


def test_board_with_only_stale_goals_chooses_nothing():
    board = GoalBoard(ArbitrationConfig(max_age_s=5.0))
    board.propose(goal(EXPLORE, 90.0))
    decision = board.decide(100.0)
    assert decision.arbitration.chosen is None and len(decision.arbitration.stale) == 1
    assert not decision.changed  # nothing before, nothing now: nothing to publish
    board.propose(goal(EXPLORE, 100.0))
    assert board.decide(101.0).changed
    assert board.decide(106.0).changed  # gone stale: the choice changed to nothing
