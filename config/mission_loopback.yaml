# The simulated mission that `./achord mission` runs: a base and two robots on one machine.
# spot1 drives 130 m down the tunnel and back (it loses comms beyond ~96 m, where the SNR
# falls to 0 dB, and its backlog drains when it returns); spot2 stays within weak comms.
# Every robot's bridge talks to the base through a simulated radio link (a UDP relay run by
# the world node) whose loss and rate follow the SNR of the path-loss model.
/world:
  ros__parameters:
    robots: [spot1, spot2]
    base_id: base
    base_position: [0.0, 0.0]
    base_bridge_port: 7400
    update_period_s: 0.1
    routes.spot1.waypoints: [0.0, 0.0, 130.0, 0.0]
    routes.spot1.speed_m_s: 4.0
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
    telemetry_bytes: 1000
/spot2/traffic_generator:
  ros__parameters:
    robot_id: spot2
    start_delay_s: 3.0
    artifact_period_s: 2.0
    artifact_count: 30
    telemetry_period_s: 0.2
    telemetry_count: 300
    telemetry_bytes: 1000

/base/mission_monitor:
  ros__parameters:
    robots: [spot1, spot2]
    artifact_count: 30
    telemetry_count: 300
    topic_pattern: '{robot}/{topic}'
