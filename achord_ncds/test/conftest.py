"""Every test of this package runs on a DDS domain of its own."""

from achord_common.testing import own_domain
import pytest


@pytest.fixture(scope='session', autouse=True)
def _own_dds_domain():
    """Run every test on a DDS domain no other run on this machine uses (or ROS_DOMAIN_ID)."""
    with own_domain():
        yield
