"""The test helpers: a test run's own DDS domain."""

import os

from achord_common.testing import own_domain
import domain_coordinator


def test_a_run_without_ros_domain_id_claims_a_domain_nobody_else_gets(monkeypatch):
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    with own_domain() as domain:
        assert 1 <= domain <= 100 and os.environ['ROS_DOMAIN_ID'] == str(domain)
        with domain_coordinator.domain_id() as other:  # as another run would claim one
            assert other != domain
    assert 'ROS_DOMAIN_ID' not in os.environ


def test_a_ros_domain_id_the_user_set_is_kept(monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '157')
    with own_domain() as domain:
        assert domain == 157 and os.environ['ROS_DOMAIN_ID'] == '157'
    assert os.environ['ROS_DOMAIN_ID'] == '157'
