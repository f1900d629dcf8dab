# A navigation goal proposed by one behaviour to the robot's goal arbiter.
# Each behaviour republishes its proposal at least once a second while it wants it; a proposal
# with active=false withdraws the source's goal at once, and an old one expires on its own.

# Sources (the arbiter's default priority: drop backtrack, return to comms, exploration).
uint8 SOURCE_DROP_BACKTRACK=1
uint8 SOURCE_RETURN_TO_COMMS=2
uint8 SOURCE_EXPLORATION=3

# Stamp: when the proposal was made (the proposer's clock); frame_id: map frame of pose.
std_msgs/Header header
# One of SOURCE_*.
uint8 source
# False: the source withdraws its goal (pose is ignored).
bool active
# Goal pose in header.frame_id, in metres.
geometry_msgs/Pose pose
# Free text for logs and diagnostics: the IRM node id of a frontier or checkpoint, ...
string label
