# What one (topic, destination) queue of a Data Reporter holds right now.

# Shared topic name.
string topic
# Robot id the queue sends to.
string destination
# Envelope.DATA_CLASS_* of the topic.
uint8 data_class
# Messages waiting for an end-to-end Ack.
uint32 queued_messages
# Sum of the payload sizes of the messages waiting for an Ack, in bytes (as compressed).
uint64 queued_bytes
# Age of the oldest message waiting, in seconds (0 when empty).
float64 oldest_age_s
# Smoothed rate at which bytes are acknowledged, in bytes per second.
float64 rate_bytes_per_s
# Estimated time to drain the queue, queued_bytes / rate, in seconds (inf while nothing drains).
float64 eta_s
# Messages dropped by a configured bound (max messages/bytes or superseding) since start.
uint64 shed_messages
