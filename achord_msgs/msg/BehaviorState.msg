# What a robot's return-to-comms behaviour is doing, published on every change and once a second.

# States.
uint8 STATE_EXPLORING=1
uint8 STATE_RETURNING=2
uint8 STATE_WAITING=3

# Stamp: when the state was taken; frame_id: map frame of target_pose.
std_msgs/Header header
# Robot id of the robot the behaviour runs on.
string robot
# One of STATE_* (achord_msgs.names.behavior_state_name gives its name).
uint8 state
# Why the behaviour entered this state or target: backlog_high, backlog_low, arrived,
# no_progress ("" at start).
string reason
# Return-to-comms episodes started since the node started (count); an episode runs from
# EXPLORING -> RETURNING until the next EXPLORING.
uint32 episode
# True while the behaviour has a target (RETURNING, WAITING).
bool has_target
# IRM node id of the target checkpoint ("base" for the base station), "" without a target.
string target_id
# Where the target is, in header.frame_id, in metres.
geometry_msgs/Pose target_pose
# Bottleneck SNR recorded at the target, in dB (inf for the base, NaN without a target).
float64 target_snr_db
# Reliable backlog the behaviour acts on (towards its configured destinations), in bytes.
uint64 backlog_bytes
# Time spent WAITING at the current target without the backlog decreasing, in seconds.
float64 seconds_without_progress
