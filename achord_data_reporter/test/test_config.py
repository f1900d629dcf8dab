"""Parameter validation of the Data Reporter: every wrong value is named in the error."""

from achord_common.data_classes import DataClass, History, qos_spec
from achord_common.param_spec import ParameterError
from achord_common.payload_codec import Codec
from achord_data_reporter.config import build_config, store_path
import pytest


def _values(**topic):
    values = {'robot_id': 'spot1', 'topic_names': ['map'],
              'topics.map.type': 'nav_msgs/msg/OccupancyGrid',
              'topics.map.destinations': ['base']}
    values.update({f'topics.map.{k}': v for k, v in topic.items()})
    return values


def test_defaults_give_a_key_topic_with_bzip2_republished_per_source():
    cfg = build_config(_values(), node_name='data_reporter')
    t = cfg.topic('map')
    assert (t.data_class, t.codec, t.local_topic) == (DataClass.KEY, Codec.BZIP2, 'map')
    assert cfg.republish_name('spot2', 'map') == 'spot2/map'
    assert cfg.republish_name('spot2', 'other') == 'spot2/other'
    assert cfg.store_path.endswith('spot1.data_reporter.sqlite3')


@pytest.mark.parametrize('key, value, needle', [
    ('data_class', 'fast', "'topics.map.data_class' = 'fast' is not one of"),
    ('codec', 'gzip', "'topics.map.codec' = 'gzip'"),
    ('type', 'OccupancyGrid', "'topics.map.type' = 'OccupancyGrid' must be a full type name"),
    ('destinations', ['spot1'], 'names this robot itself'),
    ('destinations', ['base', 'base'], 'lists a robot twice'),
    ('max_messages', -1, "'topics.map.max_messages' = -1 is out of range 0..inf"),
    ('remote_topic', '{robot}/map', 'is not a valid name template'),
    ('remote_topic', 'map', 'would loop'),
    ('qos.history', 'keep_some', "'topics.map.qos.history' = 'keep_some'"),
    # Names rcl refuses when the endpoint is created (it used to be a traceback then).
    ('local_topic', 'a//b', "'topics.map.local_topic' = 'a//b' is not a valid"),
    ('local_topic', 'a/', "'topics.map.local_topic' = 'a/' is not a valid"),
    ('local_topic', 'a~b', "'topics.map.local_topic' = 'a~b' is not a valid"),
    ('local_topic', 'maps/1', "'topics.map.local_topic' = 'maps/1' is not a valid"),
    ('local_topic', '{foo}/map', "'topics.map.local_topic' = '{foo}/map' is not a valid"),
    ('remote_topic', '{source}/a~b', 'does not give a valid ROS topic name'),
    ('remote_topic', '{source}/2d', 'does not give a valid ROS topic name'),
])
def test_wrong_topic_parameter_is_named(key, value, needle):
    with pytest.raises(ParameterError, match=needle.replace('(', r'\(').replace('.', r'\.')):
        build_config(_values(**{key: value}))


@pytest.mark.parametrize('name', ['~/map', 'robot_map', '{node}/map', 'a/b_2/_c'])
def test_valid_local_topic_names_are_taken(name):
    assert build_config(_values(local_topic=name)).topic('map').local_topic == name


def test_mission_critical_data_cannot_be_bounded():
    for bound in ('max_messages', 'max_bytes', 'keep_newest'):
        with pytest.raises(ParameterError, match=f"'topics.map.{bound}' = 5 is not allowed"):
            build_config(_values(data_class='mission-critical', **{bound: 5}))


def test_global_parameters_are_checked():
    with pytest.raises(ParameterError, match="'robot_id' = ''"):
        build_config({'robot_id': ''})
    with pytest.raises(ParameterError, match="'min_rto_s' <= 'initial_rto_s'"):
        build_config({'robot_id': 'a', 'min_rto_s': 2.0, 'initial_rto_s': 1.0})
    with pytest.raises(ParameterError, match="'max_in_flight'"):
        build_config({'robot_id': 'a', 'max_in_flight': 10_000, 'reorder_window': 100})
    with pytest.raises(ParameterError, match="'topic_names'"):
        build_config({'robot_id': 'a', 'topic_names': ['a', 'a']})


def test_qos_overrides_replace_the_class_defaults():
    cfg = build_config(_values(**{'qos.depth': 500}))
    spec = qos_spec(DataClass.KEY, dict(cfg.topic('map').qos_overrides))
    assert spec.depth == 500 and spec.history is History.KEEP_LAST


def test_empty_store_dir_means_in_memory():
    assert store_path('', 'spot1', 'data_reporter') == ''
