# One reliable message on its way from one robot's Data Reporter to another's.
# The payload is the original message, serialized (CDR) and compressed with `codec`,
# so neither the Data Reporter nor the MM bridge needs the message type at compile time.

# Data classes (DESIGN.md section 1). Time-sensitive data never travels in an Envelope.
uint8 DATA_CLASS_KEY=1
uint8 DATA_CLASS_MISSION_CRITICAL=2

# Payload codecs.
uint8 CODEC_NONE=0
uint8 CODEC_BZIP2=1
uint8 CODEC_ZLIB=2
uint8 CODEC_LZMA=3

# Robot id of the robot that produced the message (e.g. "spot1").
string source
# Robot id of the robot the message is for (e.g. "base").
string destination
# Shared topic name as configured in the deployment; both ends know it by this name.
string topic
# Full ROS type name of the payload, e.g. "std_msgs/msg/String".
string type_name
# One of DATA_CLASS_*.
uint8 data_class
# Sequence number per (source, topic), starting at 1, never reused.
uint64 seq
# One of CODEC_*.
uint8 codec
# Size of the serialized message before compression, in bytes.
uint32 raw_size
# Serialized message, compressed with `codec`. Empty in two markers (a serialized ROS
# message is never empty): with raw_size 0 a skip marker ("every seq <= seq you do not have
# was shed"); with raw_size > 0 a withheld message ("this seq is above a message-size limit
# on the path, the source does not send it": the receiver skips it, counted, and
# acknowledges it, so in-order delivery moves past it).
uint8[] payload
# Time at which the source received the message from its local publisher.
builtin_interfaces/Time stamp
# Identifies the source's store: chosen at random when the store is created. A robot whose
# store was lost or replaced starts a new epoch with sequence numbers from 1 again, and the
# receiver starts a new stream instead of taking them for duplicates.
uint64 epoch
# Every seq below `floor` was acknowledged by the destination or shed by the source, so a
# receiver that lost its state for this stream starts here instead of waiting for them.
uint64 floor
# End-to-end authentication tag: truncated HMAC-SHA256 with the team key's Envelope subkey
# over every field above except `stamp` (achord_data_reporter/envelope_auth.py says exactly
# what and how). Empty when the source runs without a key (allow_unauthenticated).
uint8[] auth
