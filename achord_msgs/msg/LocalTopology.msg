# What a robot's perception says about the tunnel around it: where the tunnel continues
# (openings not yet driven through, which the IRM records as frontiers) and whether the robot
# stands at a junction. The simulator publishes it from its tunnel world; on a robot it comes
# from the SLAM map's topological layer.

# Stamp: when the view was taken; frame_id: map frame of the points.
std_msgs/Header header
# Robot id of the robot that sees this.
string robot
# Tunnel openings in view (frontier candidates), in metres in header.frame_id.
geometry_msgs/Point[] openings
# True when the robot stands where three or more tunnel branches meet.
bool at_junction
# Number of tunnel branches that meet where the robot stands (2 on a plain stretch, 1 at a
# dead end).
uint8 branches
