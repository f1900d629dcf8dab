"""Node tests of this package run on their own DDS domain, discovering on localhost only."""

import os

from achord_common.test_session import own_dds_domain  # noqa: F401 (session fixture)

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
