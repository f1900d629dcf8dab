# A larger site: ~435 m of tunnel, five junctions, six dead-end branches and one loop
# (j1 - n1 - n2 - j2), so two robots can reach the same place by different routes and radios
# can close a ring. The main tunnel keeps line of sight to the base (weak comms end near
# j2 at 90 m); everything off it is behind rock.
#   portal (0,0) -- j1 (40,0) -- j2 (90,0) -- j3 (140,0) -- e_end (165,0)
#   loop: j1 -- n1 (40,35) -- n2 (90,35) -- j2
#   branches: n1 -> nw_end (10,35); n2 -> n_end (90,65); j2 -> s1 (90,-35);
#             j3 -> n3_end (140,30); j3 -> s3 (140,-30)
name: multi_branch
base: [0.0, 1.0]
tunnel_width_m: 4.0
start: portal
nodes:
  portal: [0.0, 0.0]
  j1: [40.0, 0.0]
  j2: [90.0, 0.0]
  j3: [140.0, 0.0]
  e_end: [165.0, 0.0]
  n1: [40.0, 35.0]
  n2: [90.0, 35.0]
  nw_end: [10.0, 35.0]
  n_end: [90.0, 65.0]
  s1: [90.0, -35.0]
  n3_end: [140.0, 30.0]
  s3: [140.0, -30.0]
edges:
  - [portal, j1]
  - [j1, j2]
  - [j2, j3]
  - [j3, e_end]
  - [j1, n1]
  - [n1, n2]
  - [n2, j2]
  - [n1, nw_end]
  - [n2, n_end]
  - [j2, s1]
  - [j3, n3_end]
  - [j3, s3]
