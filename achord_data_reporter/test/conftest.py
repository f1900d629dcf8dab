"""Shared test helpers: a settable clock."""

import os
import sys

from achord_common.testing import own_domain
from hypothesis import settings
import pytest

sys.path.insert(0, os.path.dirname(__file__))

from reporter_harness import FakeClock  # noqa: E402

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
def clock():
    return FakeClock()
