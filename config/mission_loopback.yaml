# The simulated mission that `./achord mission` runs: a base and two robots on one machine.
# spot1 sets off down a 150 m tunnel at 3 m/s and loses comms beyond ~96 m (SNR 0 dB); while
# it is out its backlog passes the 300 kB return-to-comms threshold, the behaviour says
# RETURNING and the world drives spot1 back towards the base (before the tunnel's end) until
# the backlog has drained below 200 kB and it heads out again; spot2 stays within weak comms.
# Every robot's bridge talks to the base through a simulated radio link (a UDP relay run by
# the world node) whose loss and rate follow the SNR of the path-loss model.
/world:
  ros__parameters:
    robots: [spot1, spot2]
    base_id: base
    base_position: [0.0, 0.0]
    base_bridge_port: 7400
    update_period_s: 0.1
    routes.spot1.waypoints: [0.0, 0.0, 150.0, 0.0]
    routes.spot1.speed_m_s: 3.0
    routes.spot1.start_s: 3.0
    routes.spot2.waypoints: [0.0, 0.0, 0.0, 70.0]
    routes.spot2.speed_m_s: 2.0
    routes.spot2.start_s: 3.0
    links.spot1.bridge_port: 7401
    links.spot1.relay_port: 7501
    links.spot2.bridge_port: 7402
    links.spot2.relay_port: 7502

/spot1/traffic_generator:
  ros__parameters:
    robot_id: spot1
    start_delay_s: 3.0
    artifact_period_s: 2.0
    artifact_count: 30
    telemetry_period_s: 0.2
    telemetry_count: 300
    telemetry_bytes: 6000
/spot2/traffic_generator:
  ros__parameters:
    robot_id: spot2
    start_delay_s: 3.0
    artifact_period_s: 2.0
    artifact_count: 30
    telemetry_period_s: 0.2
    telemetry_count: 300
    telemetry_bytes: 6000

/base/mission_monitor:
  ros__parameters:
    robots: [spot1, spot2]
    artifact_count: 30
    telemetry_count: 300
    topic_pattern: '{robot}/{topic}'

# --- MM bridges: each robot reaches the base through its simulated link --------------------
/base/mm_bridge:
  ros__parameters:
    robot_id: base
    bind_host: 127.0.0.1
    bind_port: 7400
    announce_period_s: 0.0      # peers are static: traffic must cross the simulated radio
    accept_announced_peers: false
    peer_ids: [spot1, spot2]
    peers.spot1.host: 127.0.0.1
    peers.spot1.port: 7501          # the simulated link, not the peer itself
    peers.spot1.rate_bytes_per_s: 250000.0
    peers.spot2.host: 127.0.0.1
    peers.spot2.port: 7502          # the simulated link, not the peer itself
    peers.spot2.rate_bytes_per_s: 250000.0
    topic_names: [artifacts, telemetry]
    topics.artifacts.data_class: mission-critical
    topics.artifacts.rate_bytes_per_s: 50000.0
    topics.telemetry.data_class: key
    topics.telemetry.rate_bytes_per_s: 150000.0
/spot1/mm_bridge:
  ros__parameters:
    robot_id: spot1
    bind_host: 127.0.0.1
    bind_port: 7401
    announce_period_s: 0.0      # peers are static: traffic must cross the simulated radio
    accept_announced_peers: false
    peer_ids: [base]
    peers.base.host: 127.0.0.1
    peers.base.port: 7501          # the simulated link, not the peer itself
    peers.base.rate_bytes_per_s: 250000.0
    topic_names: [artifacts, telemetry]
    topics.artifacts.data_class: mission-critical
    topics.artifacts.rate_bytes_per_s: 50000.0
    topics.telemetry.data_class: key
    topics.telemetry.rate_bytes_per_s: 150000.0
/spot2/mm_bridge:
  ros__parameters:
    robot_id: spot2
    bind_host: 127.0.0.1
    bind_port: 7402
    announce_period_s: 0.0      # peers are static: traffic must cross the simulated radio
    accept_announced_peers: false
    peer_ids: [base]
    peers.base.host: 127.0.0.1
    peers.base.port: 7502          # the simulated link, not the peer itself
    peers.base.rate_bytes_per_s: 250000.0
    topic_names: [artifacts, telemetry]
    topics.artifacts.data_class: mission-critical
    topics.artifacts.rate_bytes_per_s: 50000.0
    topics.telemetry.data_class: key
    topics.telemetry.rate_bytes_per_s: 150000.0

# --- Data Reporters (store_dir is set per run by the mission launcher) ------------------------
/base/data_reporter:
  ros__parameters:
    robot_id: base
    accept_unconfigured: true    # republish what robots send as <robot>/<topic>
    remote_topic_default: '{source}/{topic}'
/spot1/data_reporter:
  ros__parameters:
    robot_id: spot1
    topic_names: [artifacts, telemetry]
    topics.artifacts.type: std_msgs/msg/String
    topics.artifacts.data_class: mission-critical
    topics.artifacts.destinations: [base]
    topics.telemetry.type: std_msgs/msg/String
    topics.telemetry.data_class: key
    topics.telemetry.destinations: [base]
/spot2/data_reporter:
  ros__parameters:
    robot_id: spot2
    topic_names: [artifacts, telemetry]
    topics.artifacts.type: std_msgs/msg/String
    topics.artifacts.data_class: mission-critical
    topics.artifacts.destinations: [base]
    topics.telemetry.type: std_msgs/msg/String
    topics.telemetry.data_class: key
    topics.telemetry.destinations: [base]

# --- Behaviours: each robot's return-to-comms state machine reads its reporter's backlog ------
/spot1/return_to_comms:
  ros__parameters:
    upper_bytes: 300000   # T_B^u: spot1's backlog passes this while it is out of comms
    lower_bytes: 200000   # T_B^l
    timeout_s: 60.0
/spot2/return_to_comms:
  ros__parameters:
    upper_bytes: 300000
    lower_bytes: 200000
    timeout_s: 60.0
