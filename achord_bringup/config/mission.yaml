# The simulated mission's template: `./achord mission` expands it into the whole deployment for
# the robots asked for (`--robots N`, 1..8), written to <run dir>/deployment.yaml. What is the
# same for every robot is said once here; ids, ports, peers, shared topics' destinations, the
# queue stores, the mesh key, the radio API URL and the world's endpoints are generated.
# In the node blocks, '${robot}', '${base}' and '${run_dir}' are replaced.

mission:
  robots: 4                  # default team size (--robots)
  robot_prefix: spot         # robot ids spot1, spot2, ...
  base_id: base
  world: compact             # worlds/<name>.yaml beside this file (--world)
  worlds_dir: worlds
  seed: 1                    # seeds the channel, the dispensers' jams (--seed)
  port_base: 7400            # bridges 7400.., mesh addresses 7500.., radio API 7600 (--port-base)
  timeout_s: 300             # per 4 robots: the mission fails if the base lacks a report by then
  executor: single           # how each bring-up spins its nodes: multi | single
  start_stagger_s: 4.0       # robot k sets off k * this after the first
  speed_m_s: 2.0
  republish_depth: 1000      # history of the base's republished key topics (bursts after gaps)
  budget_to_base_bytes_per_s: 60000.0       # each bridge's link budget towards the base
  budget_to_teammate_bytes_per_s: 60000.0   # ... and each teammate (>= the topics' sum)
  # Topics that cross the radio (Data Reporter + MM bridge; time-sensitive: the MM bridge
  # alone, latest value wins, dropped after lifespan_s). to: base | team. A mission-
  # critical topic's `ordered: true` makes the receiver deliver it in order and acknowledge
  # only what it delivered (the paper's first design; `--compare ordered` runs both).
  # The allocations on a link add up to at most its budget (60000).
  shared_topics:
    artifacts: {type: std_msgs/msg/String, data_class: mission-critical,
                rate_bytes_per_s: 15000.0, to: base, ordered: false}
    telemetry: {type: std_msgs/msg/String, data_class: key, rate_bytes_per_s: 33000.0,
                to: base}
    # Each robot's pose (5 Hz from the world) reaches the base as /base/spotN/pose.
    pose: {type: geometry_msgs/msg/PoseStamped, data_class: time-sensitive,
           rate_bytes_per_s: 2000.0, to: base, lifespan_s: 0.5}
    irm_delta: {type: achord_msgs/msg/IrmDelta, data_class: key, rate_bytes_per_s: 10000.0,
                to: team, local_topic: irm/delta, remote_topic: irm/delta_in}

# Every robot's nodes (one bring-up process per robot, namespace /<robot>).
robot:
  mm_bridge: {}
  data_reporter:
    commit_period_s: 0.05      # five robots share two cores: fewer, larger store commits
  comms_model:
    mesh.robots_relay: false   # drop decisions count on placed radios, not on moving robots
    map.resolution_m: 2.0
    map.margin_m: 40.0
  irm_server:
    recorder.enabled: true
    recorder.checkpoint_spacing_m: 5.0   # the last strong place is never far behind
    recorder.visit_radius_m: 1.0   # a frontier is explored once reached, not when near: at a
                                   # junction the branches come into view only there
    markers_period_s: 5.0
    refresh.enabled: false     # checkpoints stay as measured: the path-loss prediction has no
                               # walls, and a refresh after a drop made places past a corner
                               # "strong" where no datagram passed (robots waited there)
  ncds_driver:
    serial_port: sim           # the simulated dispenser on a pty
    sim.jam_probability: 0.25  # seeded: some drops jam and are retried
    tick_period_s: 0.2
  return_to_comms:
    upper_bytes: 300000        # T_B^u
    lower_bytes: 200000        # T_B^l
    timeout_s: 60.0
  goal_arbiter: {}
  explorer:
    explore_for_s: 130.0       # then home with what was found (telemetry ends at ~124 s)
  traffic_generator:
    start_delay_s: 4.0
    artifact_period_s: 3.0
    artifact_count: 40
    artifact_bytes: 400
    telemetry_period_s: 0.2
    telemetry_count: 600       # 120 s of telemetry
    telemetry_bytes: 6000

# The base's nodes.
base:
  mm_bridge: {}
  data_reporter: {}
  irm_server:
    refresh.enabled: false     # as on the robots: checkpoints stay as measured
  mission_monitor:             # expects what every robot's traffic_generator sends
    topic_pattern: '{robot}/{topic}'

# The simulated world (tunnels, motion, the mesh radio channel).
world:
  update_period_s: 0.2
  robots_relay: false          # robots' radios are mesh clients: only the base and radios relay
