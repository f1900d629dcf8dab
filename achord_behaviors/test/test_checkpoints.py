"""Choosing where to return: nearest strong checkpoint first, then one step closer to base."""

import math

from achord_behaviors.checkpoints import BASE, Checkpoint, closer_to_base, first_target
import pytest

A = Checkpoint('a', distance_to_base_m=100.0, snr_db=20.0, distance_to_robot_m=5.0)
B = Checkpoint('b', distance_to_base_m=60.0, snr_db=35.0, distance_to_robot_m=45.0)
C = Checkpoint('c', distance_to_base_m=20.0, snr_db=19.99, distance_to_robot_m=85.0)


def test_exactly_t_c_is_strong_and_just_below_is_not():
    assert A.is_strong(20.0)
    assert not C.is_strong(20.0)


def test_first_target_is_the_strong_checkpoint_nearest_the_robot():
    assert first_target([B, A, C], 20.0) == A


def test_first_target_without_strong_checkpoints_is_base():
    assert first_target([C], 20.0) == BASE
    assert first_target([], 20.0) == BASE


def test_closer_to_base_takes_one_step_not_the_closest():
    far = Checkpoint('far', 150.0, 25.0)
    assert closer_to_base([A, B, far], far, 20.0) == A
    assert closer_to_base([A, B, far], A, 20.0) == B


def test_closer_to_base_skips_weak_checkpoints_and_ends_at_base():
    assert closer_to_base([A, B, C], B, 20.0) == BASE
    assert closer_to_base([A, B, C], BASE, 20.0) == BASE


def test_base_is_strong_at_any_threshold():
    assert BASE.is_strong(1e9) and BASE.distance_to_base_m == 0.0


@pytest.mark.parametrize('kwargs, message', [
    ({'distance_to_base_m': -1.0}, "checkpoint 'x': distance_to_base_m = -1.0"),
    ({'distance_to_robot_m': math.nan}, "checkpoint 'x': distance_to_robot_m = nan"),
    ({'snr_db': math.nan}, "checkpoint 'x': snr_db is NaN"),
])
def test_bad_checkpoint_is_rejected(kwargs, message):
    values = {'distance_to_base_m': 1.0, 'snr_db': 30.0, **kwargs}
    with pytest.raises(ValueError) as raised:
        Checkpoint('x', **values)
    assert message in str(raised.value)
