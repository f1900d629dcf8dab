# Example deployment: a base station and two robots (spot1, spot2) on one mesh.
# One block per node, addressed by its full name (namespace/node), so every robot starts with
# this same file:
#   ros2 run achord_bringup robot --nodes mm_bridge,data_reporter,comms_model,irm_server,ncds_driver,return_to_comms,explorer,goal_arbiter \
#     --ros-args --params-file config/example_deployment.yaml -r __ns:=/spot1
# (the base: --nodes mm_bridge,data_reporter,comms_model,irm_server -r __ns:=/base)
# Bridge addresses are on loopback so the example runs on one machine (test/test_config_files.py
# starts it); on robots, put each bridge's mesh address in peers.<id>.host.
# Every parameter, with its range, is in the package READMEs.
# Bridges and reporters refuse to start without the team key (README "Security"):
#   mkdir -p ~/.ros/achord && ros2 run achord_mm_bridge keygen ~/.ros/achord/team.key
# and copy that one file to every robot and the base.
# DDS stays on each robot: every ACHORD process sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# before rclpy.init unless the environment already sets a range (export it as LOCALHOST in the
# robot's service file too, for any other ROS process on the robot); only the bridges' UDP
# crosses the radio.

# --- base ------------------------------------------------------------------------------------
/base/mm_bridge:
  ros__parameters:
    robot_id: base
    bind_host: 127.0.0.1
    bind_port: 47400
    key_file: ~/.ros/achord/team.key   # the team key (README "Security": keygen, rotation)
    datagram_bytes: 1200       # every link starts here and falls back here (all paths carry it)
    max_datagram_bytes: 1472   # path MTU discovery per peer up to this (1500-byte MTU)
    peer_ids: [spot1, spot2]
    peers.spot1.host: 127.0.0.1
    peers.spot1.port: 47401
    peers.spot1.rate_bytes_per_s: 2500000.0   # 20 Mbit/s link budget
    peers.spot2.host: 127.0.0.1
    peers.spot2.port: 47402
    peers.spot2.rate_bytes_per_s: 2500000.0   # 20 Mbit/s link budget
    topic_names: [artifacts, telemetry, irm_delta, pose]
    topics.artifacts.data_class: mission-critical
    topics.artifacts.rate_bytes_per_s: 500000.0
    topics.telemetry.data_class: key
    topics.telemetry.rate_bytes_per_s: 1500000.0
    topics.irm_delta.data_class: key
    topics.irm_delta.rate_bytes_per_s: 250000.0
    topics.pose.data_class: time-sensitive   # the bridge alone: latest wins, never resent
    topics.pose.type: geometry_msgs/msg/PoseStamped
    topics.pose.rate_bytes_per_s: 5000.0     # its bounded share of each link
    # received only: robots' poses arrive as /base/spot1/pose (remote_topic {source}/{topic})
/base/data_reporter:
  ros__parameters:
    robot_id: base
    key_file: ~/.ros/achord/team.key   # the same key: Envelopes and Acks signed end to end
    store_dir: ~/.ros/achord_data_reporter
    topic_names: [irm_delta]
    topics.irm_delta.type: achord_msgs/msg/IrmDelta
    topics.irm_delta.data_class: key
    topics.irm_delta.destinations: [spot1, spot2]
    topics.irm_delta.local_topic: irm/delta
    topics.irm_delta.remote_topic: irm/delta_in
    remote_topic_default: '{source}/{topic}'   # robots' artifacts arrive as /base/spot1/artifacts
/base/comms_model:
  ros__parameters:
    robot_id: base
    base.id: base
    base.position_m: [0.0, 0.0, 0.0]
    pose_robots: [spot1, spot2]
    pose_topic: '{id}/pose'           # /base/spot1/pose: what the bridge republishes
    model.reference_loss_db: 34.0     # fitted from field data (DESIGN.md section 2)
    model.exponent: 3.83
/base/irm_server:
  ros__parameters:
    robot_id: base
    refresh.enabled: false   # checkpoints stay as measured (the path-loss model has no walls)
# --- spot1 -----------------------------------------------------------------------------------
/spot1/mm_bridge:
  ros__parameters:
    robot_id: spot1
    bind_host: 127.0.0.1
    bind_port: 47401
    key_file: ~/.ros/achord/team.key   # the team key (README "Security": keygen, rotation)
    peer_ids: [base, spot2]
    peers.base.host: 127.0.0.1
    peers.base.port: 47400
    peers.base.rate_bytes_per_s: 2500000.0   # 20 Mbit/s link budget
    peers.spot2.host: 127.0.0.1
    peers.spot2.port: 47402
    peers.spot2.rate_bytes_per_s: 2500000.0   # 20 Mbit/s link budget
    topic_names: [artifacts, telemetry, irm_delta, pose]
    topics.artifacts.data_class: mission-critical
    topics.artifacts.rate_bytes_per_s: 500000.0
    topics.telemetry.data_class: key
    topics.telemetry.rate_bytes_per_s: 1500000.0
    topics.irm_delta.data_class: key
    topics.irm_delta.rate_bytes_per_s: 250000.0
    topics.pose.data_class: time-sensitive   # the bridge alone: latest wins, never resent
    topics.pose.type: geometry_msgs/msg/PoseStamped
    topics.pose.rate_bytes_per_s: 5000.0     # its bounded share of each link
    topics.pose.destinations: [base]         # this robot's pose, to the base
    topics.pose.lifespan_s: 0.5
/spot1/data_reporter:
  ros__parameters:
    robot_id: spot1
    key_file: ~/.ros/achord/team.key   # the same key: Envelopes and Acks signed end to end
    store_dir: ~/.ros/achord_data_reporter
    topic_names: [artifacts, telemetry, irm_delta]
    topics.artifacts.type: std_msgs/msg/String
    topics.artifacts.data_class: mission-critical
    topics.artifacts.destinations: [base]
    topics.telemetry.type: std_msgs/msg/String
    topics.telemetry.data_class: key
    topics.telemetry.destinations: [base]
    topics.telemetry.keep_newest: 1000          # supersede beyond 1000 queued (counted)
    topics.irm_delta.type: achord_msgs/msg/IrmDelta
    topics.irm_delta.data_class: key
    topics.irm_delta.destinations: [base, spot2]
    topics.irm_delta.local_topic: irm/delta
    topics.irm_delta.remote_topic: irm/delta_in
/spot1/comms_model:
  ros__parameters:
    robot_id: spot1
    base.id: base
    base.position_m: [0.0, 0.0, 0.0]
    pose_robots: [spot1, spot2]
    pose_topic: '/{id}/pose'
    model.reference_loss_db: 34.0     # fitted from field data (DESIGN.md section 2)
    model.exponent: 3.83
/spot1/irm_server:
  ros__parameters:
    robot_id: spot1
    recorder.enabled: true   # breadcrumbs, checkpoints, frontiers, drop intents into the IRM
    refresh.enabled: false   # checkpoints stay as measured (the path-loss model has no walls)
/spot1/return_to_comms:
  ros__parameters:
    backlog_destinations: [base]   # the backlog that counts: data for the base
    upper_bytes: 300000   # T_B^u: backlog that triggers a return to comms
    lower_bytes: 200000   # T_B^l: backlog below which exploration resumes
    timeout_s: 60.0
/spot1/ncds_driver:
  ros__parameters:
    robot_id: spot1
    serial_port: sim        # the dispenser's serial device, e.g. /dev/ttyUSB0
    slots: 6
    drop_below_snr_db: 23.0
/spot1/explorer:
  ros__parameters:
    robot_id: spot1
/spot1/goal_arbiter:
  ros__parameters:
    robot_id: spot1
# --- spot2 -----------------------------------------------------------------------------------
/spot2/mm_bridge:
  ros__parameters:
    robot_id: spot2
    bind_host: 127.0.0.1
    bind_port: 47402
    key_file: ~/.ros/achord/team.key   # the team key (README "Security": keygen, rotation)
    peer_ids: [base, spot1]
    peers.base.host: 127.0.0.1
    peers.base.port: 47400
    peers.base.rate_bytes_per_s: 2500000.0   # 20 Mbit/s link budget
    peers.spot1.host: 127.0.0.1
    peers.spot1.port: 47401
    peers.spot1.rate_bytes_per_s: 2500000.0   # 20 Mbit/s link budget
    topic_names: [artifacts, telemetry, irm_delta, pose]
    topics.artifacts.data_class: mission-critical
    topics.artifacts.rate_bytes_per_s: 500000.0
    topics.telemetry.data_class: key
    topics.telemetry.rate_bytes_per_s: 1500000.0
    topics.irm_delta.data_class: key
    topics.irm_delta.rate_bytes_per_s: 250000.0
    topics.pose.data_class: time-sensitive   # the bridge alone: latest wins, never resent
    topics.pose.type: geometry_msgs/msg/PoseStamped
    topics.pose.rate_bytes_per_s: 5000.0     # its bounded share of each link
    topics.pose.destinations: [base]         # this robot's pose, to the base
    topics.pose.lifespan_s: 0.5
/spot2/data_reporter:
  ros__parameters:
    robot_id: spot2
    key_file: ~/.ros/achord/team.key   # the same key: Envelopes and Acks signed end to end
    store_dir: ~/.ros/achord_data_reporter
    topic_names: [artifacts, telemetry, irm_delta]
    topics.artifacts.type: std_msgs/msg/String
    topics.artifacts.data_class: mission-critical
    topics.artifacts.destinations: [base]
    topics.telemetry.type: std_msgs/msg/String
    topics.telemetry.data_class: key
    topics.telemetry.destinations: [base]
    topics.telemetry.keep_newest: 1000          # supersede beyond 1000 queued (counted)
    topics.irm_delta.type: achord_msgs/msg/IrmDelta
    topics.irm_delta.data_class: key
    topics.irm_delta.destinations: [base, spot1]
    topics.irm_delta.local_topic: irm/delta
    topics.irm_delta.remote_topic: irm/delta_in
/spot2/comms_model:
  ros__parameters:
    robot_id: spot2
    base.id: base
    base.position_m: [0.0, 0.0, 0.0]
    pose_robots: [spot1, spot2]
    pose_topic: '/{id}/pose'
    model.reference_loss_db: 34.0     # fitted from field data (DESIGN.md section 2)
    model.exponent: 3.83
/spot2/irm_server:
  ros__parameters:
    robot_id: spot2
    recorder.enabled: true   # breadcrumbs, checkpoints, frontiers, drop intents into the IRM
    refresh.enabled: false   # checkpoints stay as measured (the path-loss model has no walls)
/spot2/return_to_comms:
  ros__parameters:
    backlog_destinations: [base]   # the backlog that counts: data for the base
    upper_bytes: 300000   # T_B^u: backlog that triggers a return to comms
    lower_bytes: 200000   # T_B^l: backlog below which exploration resumes
    timeout_s: 60.0
/spot2/ncds_driver:
  ros__parameters:
    robot_id: spot2
    serial_port: sim        # the dispenser's serial device, e.g. /dev/ttyUSB0
    slots: 6
    drop_below_snr_db: 23.0
/spot2/explorer:
  ros__parameters:
    robot_id: spot2
/spot2/goal_arbiter:
  ros__parameters:
    robot_id: spot2
