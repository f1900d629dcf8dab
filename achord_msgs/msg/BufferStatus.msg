# All queues of one robot's Data Reporter, published at 1 Hz for autonomy to read.

# Stamp: when the status was taken.
std_msgs/Header header
# Robot id of the reporting robot.
string robot
# One entry per (topic, destination).
TopicBuffer[] topics
# Sum of queued_messages over topics.
uint32 total_messages
# Sum of queued_bytes over topics, in bytes.
uint64 total_bytes
# Estimated time to drain every queue, in seconds (inf while something waits and nothing drains).
float64 total_eta_s
