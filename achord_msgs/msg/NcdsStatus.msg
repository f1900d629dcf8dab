# State of one robot's Node-Communication Deployment System (radio dispenser and drop scheduler).

# What the robot believes each slot holds.
uint8 SLOT_LOADED=0
uint8 SLOT_USED=1
uint8 SLOT_JAMMED=2
uint8 SLOT_EMPTY=3
uint8 SLOT_FAILED=4

# Drop scheduler phases.
uint8 PHASE_IDLE=0
uint8 PHASE_BACKTRACKING=1
uint8 PHASE_ANNOUNCED=2
uint8 PHASE_DROPPING=3
uint8 PHASE_BACKOFF=4
uint8 PHASE_EXHAUSTED=5

# Stamp: when the status was taken.
std_msgs/Header header
# Robot id of the robot carrying the dispenser.
string robot
# Drop scheduler phase: one of PHASE_* (achord_msgs.names.ncds_phase_name gives its name).
uint8 phase
# One SLOT_* value per dispenser slot, slot 0 first.
uint8[] slots
# Slots that may still hold a droppable radio (count).
uint8 remaining
# Radios this robot dropped since start (count).
uint32 drops
# DROP attempts answered JAMMED since start (count).
uint32 jams
# DROP attempts that got no reply in time since start (count).
uint32 timeouts
# True while the serial link to the dispenser is open.
bool link_up
# Drops skipped because a teammate's intended or dropped radio would cover the place (count).
uint32 skipped_for_teammate
# Drops whose site was a backtrack along the robot's path, not where the trigger fired (count).
uint32 backtracks
# True when no loaded slot is left: the robot keeps exploring without dropping.
bool empty
