# IRM records that changed in (from_version, to_version] of the sender's IRM.
# Travels as key data (ordered, complete) through the Data Reporter; merging it is idempotent.

# Stamp: when the delta was taken.
std_msgs/Header header
# Robot id of the IRM the delta was taken from.
string origin
# Version the delta starts after (0: the whole graph).
uint64 from_version
# Sender's IRM version the delta brings a receiver up to.
uint64 to_version
# Changed nodes, including tombstones.
IrmNode[] nodes
# Changed edges, including tombstones.
IrmEdge[] edges
