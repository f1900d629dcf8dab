"""Node tests of this package run on their own DDS domain, discovering on localhost only."""

import os

from achord_common.testing import own_domain
import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'


@pytest.fixture(scope='session', autouse=True)
def _own_dds_domain():
    """Run every test on a DDS domain no other run on this machine uses (or ROS_DOMAIN_ID)."""
    with own_domain():
        yield
