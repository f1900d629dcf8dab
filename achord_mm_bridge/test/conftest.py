"""Fixtures of the node tests: a fresh rclpy context each, and a team key file."""

from achord_common.test_session import own_dds_domain  # noqa: F401 (session fixture)
from achord_common.testing import fresh_context
import pytest


@pytest.fixture
def ctx():
    with fresh_context() as context:
        yield context


@pytest.fixture
def key_file(tmp_path):
    path = tmp_path / 'key'
    path.write_text('ab' * 32)
    return path
