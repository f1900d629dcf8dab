# Where the robot is and how good its link to base is there, as the NCDS drop scheduler reads it.

# Stamp: when the SNR was measured; frame_id: map frame of position.
std_msgs/Header header
# Robot position, in metres in header.frame_id (z unused).
geometry_msgs/Point position
# Bottleneck SNR of the best route to base (weakest link on it), in dB.
float64 bottleneck_snr_db
