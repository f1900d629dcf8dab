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
# The bridge's session: the wall clock in ns when it started (a restart makes a newer one).
uint64 epoch
# Number of this publication within the epoch, from 1: a reporter takes a status only if
# its (epoch, seq) is newer than the last it took (a replayed one is refused).
uint64 seq
# Team-key tag (truncated HMAC-SHA256, 'link_status' subkey) over every other field
# (achord_common/link_status_auth.py); empty when the bridge runs without a key.
uint8[] auth
