# A robot's claim on a relay-radio drop location, shared so two robots do not drop in one place.
# A robot announces KIND_INTENT before it drops and KIND_DROPPED once the radio is down;
# KIND_WITHDRAWN gives an intent up (the robot backed off, or the drop failed).
# Inside a robot the NCDS publishes these to its IRM server, which turns them into IRM nodes
# (intent `<robot>/intent`, radio `radio:<robot>/radio<slot>`) that teammates receive.

uint8 KIND_INTENT=1
uint8 KIND_DROPPED=2
uint8 KIND_WITHDRAWN=3
# slot value when the claim refers to no slot (intents).
uint8 SLOT_NONE=255

# Stamp: when the claim was made (the robot's own clock: receivers never compare it with theirs); frame_id: map frame of position.
std_msgs/Header header
# Robot id of the claiming robot (e.g. "spot1").
string robot
# KIND_INTENT, KIND_DROPPED or KIND_WITHDRAWN.
uint8 kind
# Where the radio is (to be) dropped, in metres in header.frame_id (z unused, 0).
geometry_msgs/Point position
# Dispenser slot the radio came from (KIND_DROPPED), else SLOT_NONE.
uint8 slot
