"""Every ACHORD process keeps DDS discovery on its host unless the deployment says otherwise."""

from achord_common.entrypoint import confine_discovery


def test_an_unset_range_becomes_localhost():
    env = {}
    assert confine_discovery(env) is None
    assert env == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    empty = {'ROS_AUTOMATIC_DISCOVERY_RANGE': ' '}
    assert confine_discovery(empty) is None
    assert empty['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_a_range_the_deployment_chose_is_kept_and_a_wide_one_warned_about():
    for value in ('LOCALHOST', 'OFF'):
        env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': value}
        assert confine_discovery(env) is None and env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == value
    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    warning = confine_discovery(env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET' in warning and 'leave this robot' in warning


def test_static_peers_are_warned_about_even_with_localhost():
    env = {'ROS_STATIC_PEERS': '10.0.0.7'}
    warning = confine_discovery(env)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS=10.0.0.7' in warning
