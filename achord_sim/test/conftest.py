"""Every test of this package runs on a DDS domain of its own."""

from achord_common.test_session import own_dds_domain  # noqa: F401 (session fixture)
