# All peer links of one robot's MM bridge, published at 1 Hz.

# Stamp: when the status was taken.
std_msgs/Header header
# Robot id of the reporting robot.
string robot
# The bridge's max_message_bytes: the largest serialized message it carries (0: not said).
# A reporter refuses larger local messages and withholds larger queued ones.
uint64 max_message_bytes
# One entry per known peer.
PeerLink[] peers
