"""Data classes parse from YAML spellings and carry the QoS of DESIGN.md section 5."""

import math

from achord_common.data_classes import (DataClass, Durability, History, qos_spec,
                                        Reliability)
import pytest


@pytest.mark.parametrize('text, expected', [
    ('key', DataClass.KEY), ('KEY', DataClass.KEY),
    ('mission-critical', DataClass.MISSION_CRITICAL),
    ('mission_critical', DataClass.MISSION_CRITICAL),
    ('time-sensitive', DataClass.TIME_SENSITIVE), (' status ', DataClass.STATUS),
])
def test_data_class_parses_yaml_spellings(text, expected):
    assert DataClass.parse(text) is expected


def test_unknown_data_class_names_the_allowed_ones():
    with pytest.raises(ValueError, match='key, mission-critical, time-sensitive, status'):
        DataClass.parse('urgent')


def test_only_key_data_is_ordered_and_only_reliable_classes_cross_robots():
    assert [c for c in DataClass if c.ordered] == [DataClass.KEY]
    assert {c for c in DataClass if c.reliable_across_robots} == {
        DataClass.KEY, DataClass.MISSION_CRITICAL}


def test_mission_critical_backlog_is_released_before_key():
    assert DataClass.MISSION_CRITICAL.release_priority < DataClass.KEY.release_priority


def test_key_is_reliable_transient_local_keep_last():
    spec = qos_spec(DataClass.KEY)
    assert (spec.reliability, spec.durability, spec.history) == (
        Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, History.KEEP_LAST)
    assert spec.depth > 1


def test_mission_critical_keeps_all():
    spec = qos_spec(DataClass.MISSION_CRITICAL)
    assert (spec.reliability, spec.durability, spec.history) == (
        Reliability.RELIABLE, Durability.TRANSIENT_LOCAL, History.KEEP_ALL)


def test_time_sensitive_is_best_effort_newest_only_with_lifespan():
    spec = qos_spec(DataClass.TIME_SENSITIVE)
    assert (spec.reliability, spec.durability, spec.history, spec.depth) == (
        Reliability.BEST_EFFORT, Durability.VOLATILE, History.KEEP_LAST, 1)
    assert math.isfinite(spec.lifespan_s)


def test_status_is_reliable_volatile_keep_last_one():
    spec = qos_spec(DataClass.STATUS)
    assert (spec.reliability, spec.durability, spec.depth) == (
        Reliability.RELIABLE, Durability.VOLATILE, 1)


def test_per_topic_overrides_replace_fields_and_keep_the_rest():
    spec = qos_spec(DataClass.KEY, {'depth': 7, 'durability': 'volatile'})
    assert spec.depth == 7 and spec.durability is Durability.VOLATILE
    assert spec.reliability is Reliability.RELIABLE


@pytest.mark.parametrize('overrides, message', [
    ({'depht': 3}, "unknown qos field 'depht'"),
    ({'reliability': 'sometimes'}, "qos field 'reliability'"),
    ({'depth': 0}, 'must be >= 1'),
    ({'lifespan_s': -1.0}, 'must be > 0'),
])
def test_bad_overrides_are_rejected_with_the_field_named(overrides, message):
    with pytest.raises(ValueError, match=message):
        qos_spec(DataClass.KEY, overrides)
