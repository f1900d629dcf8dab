"""Fixtures of the node tests: a fresh rclpy context each, and a team key file."""

from achord_common.testing import fresh_context, own_domain
from hypothesis import settings
import pytest

# Property tests draw the same examples on every run (a failure is reproducible, a pass means
# the same thing each time) and have no time limit per example (the machine may be loaded):
# every @settings in the tests inherits these.
settings.register_profile('achord', derandomize=True, deadline=None)
settings.load_profile('achord')


@pytest.fixture(scope='session', autouse=True)
def _own_dds_domain():
    """Run every test on a DDS domain no other run on this machine uses (or ROS_DOMAIN_ID)."""
    with own_domain():
        yield


@pytest.fixture
def ctx():
    with fresh_context() as context:
        yield context


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / 'key'
    path.write_text('ab' * 32)
    return path
