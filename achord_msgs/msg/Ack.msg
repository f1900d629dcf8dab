# End-to-end acknowledgement from a receiving Data Reporter to the sender, per (source, topic).
# It is cumulative with selective ranges above the cumulative point, so one Ack covers many
# messages and a lost Ack is repaired by the next one.

# Robot id of the robot that received the data (the Ack's sender).
string source
# Robot id of the robot whose data is acknowledged (the data's source).
string destination
# Shared topic name the acknowledged messages belong to.
string topic
# Every sequence number <= cumulative has been received (0: none yet).
uint64 cumulative
# Received ranges above `cumulative`, ascending and disjoint.
SeqRange[] ranges
# Time at which the Ack was produced.
builtin_interfaces/Time stamp
# The epoch of the acknowledged data (its Envelopes' epoch): a source ignores Acks of
# another epoch, which describe a store it no longer has.
uint64 epoch
# The receiver's max_message_bytes (0: not said): a message above it is refused by the
# receiver and acknowledged all the same, so the stream goes on past it. The source counts a
# message this Ack covers whose raw_size is above it as refused (lost by policy), not
# delivered, and sends later ones above it withheld (see Envelope.msg).
uint64 max_message_bytes
# End-to-end authentication tag: truncated HMAC-SHA256 with the team key's Ack subkey over
# every field above except `stamp` (achord_data_reporter/envelope_auth.py). Empty when the
# receiver runs without a key (allow_unauthenticated).
uint8[] auth
