"""
What every package's test session shares; a conftest imports it.

    from achord_common.test_session import own_dds_domain  # noqa: F401 (a session fixture)

Importing it also loads the `achord` Hypothesis profile when Hypothesis is installed: property
tests draw the same examples on every run (a failure is reproducible, a pass means the same
thing each time) and have no time limit per example (the machine may be loaded).
"""

from __future__ import annotations

from typing import Iterator

from achord_common.testing import own_domain
import pytest

try:
    from hypothesis import settings
except ImportError:  # a package whose tests draw no examples
    settings = None
else:
    settings.register_profile('achord', derandomize=True, deadline=None)
    settings.load_profile('achord')


@pytest.fixture(scope='session', autouse=True)
def own_dds_domain() -> Iterator[int]:
    """Run every test on a DDS domain no other run on this machine uses (or ROS_DOMAIN_ID)."""
    with own_domain() as domain:
        yield domain
