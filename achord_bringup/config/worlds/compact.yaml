# The default simulated site: a main tunnel of ~180 m from the portal with three side
# branches. Sized for 4 robots at 2-3 m/s over ~2.5 min of mission: line of sight to the base
# ends at the bend at 70 m (after it rock stands between a robot and the base), each side
# branch turns out of sight at its junction, and direct comms (SNR 0 dB at ~96 m in line of
# sight, strong >= 20 dB only within ~29 m) end well before the far end, so robots must drop
# radios to keep a route to the base.
#   portal (0,0) -- j1 (40,0) -- bend (70,0) -- j2 (85,15) -- j3 (130,15) -- end (180,15)
#   j1: branch A south 30 m, then east 30 m (60 m)
#   j2: branch B north 60 m, then east 20 m (80 m)
#   j3: branch C south 40 m
name: compact
base: [0.0, 1.0]
tunnel_width_m: 4.0
start: portal
nodes:
  portal: [0.0, 0.0]
  j1: [40.0, 0.0]
  bend: [70.0, 0.0]
  j2: [85.0, 15.0]
  j3: [130.0, 15.0]
  end: [180.0, 15.0]
  a1: [40.0, -30.0]
  a_end: [70.0, -30.0]
  b1: [85.0, 75.0]
  b_end: [105.0, 75.0]
  c_end: [130.0, -25.0]
edges:
  - [portal, j1]
  - [j1, bend]
  - [bend, j2]
  - [j2, j3]
  - [j3, end]
  - [j1, a1]
  - [a1, a_end]
  - [j2, b1]
  - [b1, b_end]
  - [j3, c_end]
