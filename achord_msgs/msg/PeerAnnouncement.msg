# A bridge tells the others where it listens, so a robot that appears with a new address is found.

# Robot id of the announcing robot.
string robot
# Host name or IP address its UDP socket listens on.
string host
# UDP port its socket listens on (1..65535).
uint16 port
# Session epoch: changes every time the bridge starts, so peers reset their replay windows.
uint64 epoch
