# Where one member of the radio mesh (base, robot or dropped radio) is, for the comms model.
# Robots publish their own state about once a second; a dispenser publishes each radio it drops.

# Kinds of mesh member.
uint8 KIND_BASE=1
uint8 KIND_ROBOT=2
uint8 KIND_RADIO=3

# Stamp: when the position was valid; frame_id: the map frame the position is in.
std_msgs/Header header
# Unique id of the member in the mesh (robot id, radio id or "base").
string id
# One of KIND_*.
uint8 kind
# Antenna position in the map frame, in metres.
geometry_msgs/Point position
# Transmit power in dBm (NaN: the comms model's default).
float64 tx_power_dbm
# Noise floor at this member's receiver in dBm (NaN: the comms model's default).
float64 noise_dbm
# True: the member left the mesh (radio lost or robot gone); position is ignored.
bool removed
