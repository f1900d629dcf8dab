"""Test settings of achord_ncds."""

import os

# The node tests use DDS; the machine is shared, so this package has a domain of its own. Set
# here, before any test module creates an rclpy context.
os.environ['ROS_DOMAIN_ID'] = '63'
