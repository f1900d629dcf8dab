# Bottleneck SNR to base of every robot the comms model knows, published together.

# Stamp: when the routes were computed.
std_msgs/Header header
# One entry per robot.
BottleneckSnr[] robots
