# One node of the Information RoadMap (IRM), as a last-writer-wins record.
# Merges keep, per id, the record with the greatest (stamp, origin); deleted records are
# tombstones that win like any other write.

# Node types.
uint8 TYPE_FRONTIER=1
uint8 TYPE_BREADCRUMB=2
uint8 TYPE_COMMS_CHECKPOINT=3
uint8 TYPE_DROPPED_RADIO=4
uint8 TYPE_RADIO_DEPLOYMENT_INTENT=5
uint8 TYPE_BASE=6

# Comms classes: strong if snr_db >= T_C (20 dB default), weak if >= 0 dB, else none.
uint8 COMMS_NONE=0
uint8 COMMS_WEAK=1
uint8 COMMS_STRONG=2

# Unique node id across the team (e.g. "spot1/cp/12").
string id
# One of TYPE_*.
uint8 type
# Position in the shared map frame, in metres.
geometry_msgs/Point position
# Bottleneck SNR to base at a comms checkpoint, in dB (NaN: unknown / not a checkpoint).
float64 snr_db
# One of COMMS_*; filled by the sender from snr_db, recomputed by the receiver.
uint8 comms_class
# Free text: radio id of a dropped radio, robot id of a deployment intent, ...
string label
# Robot id of the writer (second key of the last-writer-wins order).
string origin
# Time of the write (first key of the last-writer-wins order).
builtin_interfaces/Time stamp
# True: the node was deleted (tombstone).
bool deleted
