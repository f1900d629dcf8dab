# All peer links of one robot's MM bridge, published at 1 Hz.

# Stamp: when the status was taken.
std_msgs/Header header
# Robot id of the reporting robot.
string robot
# One entry per known peer.
PeerLink[] peers
