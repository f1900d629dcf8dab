"""Shared test helpers: a settable clock."""

import os
import sys

from achord_common.test_session import own_dds_domain  # noqa: F401 (session fixture)
import pytest

sys.path.insert(0, os.path.dirname(__file__))

from reporter_harness import FakeClock  # noqa: E402


@pytest.fixture
def clock():
    return FakeClock()
