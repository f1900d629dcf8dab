"""Node tests of this package run on their own DDS domain, discovering on localhost only."""

import os

# One domain for this package's node tests (the contract gives each team member 20..99), so a
# teammate's tests running at the same time never see our topics, nor we theirs.
os.environ['ROS_DOMAIN_ID'] = '67'
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
